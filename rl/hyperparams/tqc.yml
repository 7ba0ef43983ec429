# python -m rl train --algo tqc's defaults per level (rl.training.recipe). Not searched:
# sb3-contrib's TQC defaults (25 quantiles, 2 dropped per critic), with the aim level's reward
# shaping and normalisation from the PPO study, and 8 envs with 2 gradient steps per vector
# step, as sac.yml.
aim:
  n_envs: 8
  normalize: obs
  shaping: line
  sac:
    learning_starts: 10000
    gradient_steps: 2
    gamma: 0.98
