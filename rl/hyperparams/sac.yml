# python -m rl train --algo sac's defaults per level (rl.training.recipe). Not searched: SB3's
# SAC defaults, with the aim level's reward shaping and normalisation from the PPO study, and 8
# envs with 2 gradient steps per vector step so that 2 M steps fit about an hour on one core.
aim:
  n_envs: 8
  normalize: obs
  shaping: line
  sac:
    learning_starts: 10000
    gradient_steps: 2
    gamma: 0.98
