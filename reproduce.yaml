# The budgets of `make reproduce PROFILE=...`; dvc.yaml's stages read them.
# smoke: CI's, a few minutes, figures meaningless; quick: about an hour on two cores, labelled so
# on every page it writes; full: the budgets of the figures in docs/results.md.
profiles:
  smoke:
    label: "smoke profile: tiny budgets that show each stage runs; its figures mean nothing"
    page: runs/reproduce/smoke/results  # writes nowhere under docs/
    train_frames: 48
    val_frames: 16
    test_frames: 16
    epochs: 1
    batch_size: 8
    seq_episodes: 2
    bench_frames: 64
  quick:
    label: "quick profile: about an hour on two cores; short budgets give lower figures than the full profile's"
    page: docs/reproduce/quick
    train_frames: 4000
    val_frames: 300
    test_frames: 300
    epochs: 4
    batch_size: 32
    seq_episodes: 12
    bench_frames: 5000
  full:
    label: "full profile: the detector's and the paper level's budgets of docs/results.md, and 3 M env steps a seed from the state on aim"
    page: docs/reproduce/full
    train_frames: 12000
    val_frames: 500
    test_frames: 1000
    epochs: 8
    batch_size: 32
    seq_episodes: 60
    bench_frames: 50000

# PPO from the simulator's state on a level, then that level's report: one entry a profile and level
# (`profile`: whose folder it writes into; `seeds`: trained one after the other)
trainings:
  smoke-aim:
    profile: smoke
    level: aim
    env: BucketStrikeAim-Oracle-v0
    steps: 1024
    seeds: "0"
    train_args: "--n-envs 2 --ppo.n-steps 128 --ppo.batch-size 64 --eval-freq 512 --eval-episodes 2 --vec dummy"
    report_args: "--episodes 4 --ys 0.005 --tolerance-episodes 0"
  smoke-paper:
    profile: smoke
    level: paper
    env: BucketStrike-Oracle-v0
    steps: 1024
    seeds: "0"
    train_args: "--n-envs 2 --ppo.n-steps 128 --ppo.batch-size 64 --eval-freq 512 --eval-episodes 2 --vec dummy"
    report_args: "--episodes 4 --ys 0.005 --tolerance-episodes 0"
  quick-aim:
    profile: quick
    level: aim
    env: BucketStrikeAim-Oracle-v0
    steps: 200000
    seeds: "0 1 2"
    train_args: "--eval-freq 50000 --eval-episodes 20 --vec dummy"
    report_args: "--episodes 100 --ys 0.005 0.1 --tolerance-episodes 0"
  quick-paper:
    profile: quick
    level: paper
    env: BucketStrike-Oracle-v0
    steps: 150000
    seeds: "0"
    train_args: "--n-envs 2 --eval-freq 50000 --eval-episodes 10"
    report_args: "--episodes 100 --ys 0.005 0.01 0.02 0.05 0.1 --tolerance-episodes 0"
  full-aim:
    profile: full
    level: aim
    env: BucketStrikeAim-Oracle-v0
    steps: 3000000
    seeds: "0 1 2"
    train_args: "--eval-freq 100000 --eval-episodes 50 --checkpoint-freq 250000 --vec dummy"
    report_args: "--episodes 300"
  full-paper:
    profile: full
    level: paper
    env: BucketStrike-Oracle-v0
    steps: 150000
    seeds: "0 1 2"
    train_args: "--n-envs 2 --eval-freq 50000 --eval-episodes 10"
    report_args: "--episodes 300 --ys 0.005 0.01 0.02 0.05 0.1"
