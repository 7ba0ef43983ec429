# python -m rl train's defaults per level (rl.training.recipe), as rl-zoo3 keeps
# hyperparams/ppo.yml. An option given on the command line overrides its entry here.
