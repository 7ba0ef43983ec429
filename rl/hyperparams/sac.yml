# python -m rl train --algo sac's defaults per level (rl.training.recipe). Not searched: SB3's
# SAC defaults, with the aim level's reward (the line shaping, the no-contact charge) and
# observation normalisation from the PPO study, and 16 envs with 2 gradient steps per vector
# step (one update per 8 env steps), so that a seed's gradient steps cost about what its env
# steps do on one core (docs/results.md, "Off-policy rows").
aim:
  n_envs: 16
  normalize: obs
  shaping: line
  no_contact_final: true
  sac:
    learning_starts: 10000
    gradient_steps: 2
    gamma: 0.98
