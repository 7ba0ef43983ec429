# python -m rl train's defaults per level (rl.training.recipe), as rl-zoo3 keeps
# hyperparams/ppo.yml. An option given on the command line overrides its entry here.
#
# aim: trial 12 of `python -m rl tune --env BucketStrikeAim-Oracle-v0 --trial-timesteps 300000`
# (docs/results.md, "The recipe study"), its values rounded to three significant figures, with
# two changes not searched: no_contact_final (of three seeds of trial 12's recipe alone, one
# learned to hover without striking and scored 0 % to 800,000 steps) and a linear step size
# (the two that learned plateaued at 80-92 % of the evaluations from 700,000 steps on).
aim: &aim
  n_envs: 16
  normalize: obs
  shaping: line
  no_contact_final: true
  ppo:
    learning_rate: 0.000248
    lr_schedule: linear
    n_steps: 256
    batch_size: 512
    n_epochs: 10
    gamma: 0.98
    gae_lambda: 0.98
    clip_range: 0.2
    ent_coef: 0.0
    net_arch: [256, 256]
    log_std_init: -1.28

# rolling and obstacles: aim's recipe as it stands (not searched on those levels).
rolling: *aim
obstacles: *aim
