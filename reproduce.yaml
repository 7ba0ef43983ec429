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
    label: "full profile: the detector's and the paper level's budgets of docs/results.md, and the shipped aim policies' chain (the striker cloned, then 600,000 PPO steps a seed from the state, then 81,920 through the tracker of the profile's aim detector)"
    page: docs/reproduce/full
    train_frames: 12000
    val_frames: 500
    test_frames: 1000
    epochs: 8
    batch_size: 32
    seq_episodes: 60
    bench_frames: 50000

# PPO from the simulator's state on a level, then that level's report: one entry a profile and level
# (`profile`: whose folder it writes into; `seeds`: trained one after the other). On aim, the shipped
# policies' chain: the striker cloned first (--warm-start striker, docs/recipes.md), then PPO; on the
# paper level, PPO from scratch with aim's recipe, as `make demo` trains it (the level has none of its own).
trainings:
  smoke-aim:
    profile: smoke
    level: aim
    env: BucketStrikeAim-Oracle-v0
    steps: 1024
    seeds: "0"
    train_args: "--warm-start striker --warm-start-episodes 4 --warm-start-updates 20 --ppo.log-std-init -2.0 --ppo.learning-rate 0.0001 --n-envs 2 --ppo.n-steps 128 --ppo.batch-size 64 --eval-freq 512 --eval-episodes 2 --vec dummy"
    report_args: "--episodes 4 --ys 0.005 --tolerance-episodes 0"
  smoke-paper:
    profile: smoke
    level: paper
    env: BucketStrike-Oracle-v0
    steps: 1024
    seeds: "0"
    train_args: "--recipe aim --n-envs 2 --ppo.n-steps 128 --ppo.batch-size 64 --eval-freq 512 --eval-episodes 2 --vec dummy"
    report_args: "--episodes 4 --ys 0.005 --tolerance-episodes 0"
  quick-aim:
    profile: quick
    level: aim
    env: BucketStrikeAim-Oracle-v0
    steps: 200000
    seeds: "0 1 2"
    train_args: "--warm-start striker --ppo.log-std-init -2.0 --ppo.learning-rate 0.0001 --eval-freq 50000 --eval-episodes 20 --vec dummy"
    report_args: "--episodes 100 --ys 0.005 0.1 --tolerance-episodes 0"
  quick-paper:
    profile: quick
    level: paper
    env: BucketStrike-Oracle-v0
    steps: 100000
    seeds: "0"
    train_args: "--recipe aim --eval-freq 50000 --eval-episodes 10 --vec dummy"
    report_args: "--episodes 100 --ys 0.005 0.01 0.02 0.05 0.1 --tolerance-episodes 0"
  full-aim:
    profile: full
    level: aim
    env: BucketStrikeAim-Oracle-v0
    steps: 600000
    seeds: "0 1 2"
    train_args: "--warm-start striker --ppo.log-std-init -2.0 --ppo.learning-rate 0.0001 --eval-freq 25000 --eval-episodes 40 --checkpoint-freq 100000 --vec dummy"
    report_args: "--episodes 300"
  full-paper:
    profile: full
    level: paper
    env: BucketStrike-Oracle-v0
    steps: 100000
    seeds: "0 1 2"
    train_args: "--recipe aim --eval-freq 50000 --eval-episodes 10 --vec dummy"
    report_args: "--episodes 300 --ys 0.005 0.01 0.02 0.05 0.1"

# The shipped policies' last stage: from each seed of a training's stage from the state, PPO through
# the tracker of the profile's detector of that level (`aim_detector`, trained on the aim level's own
# frames on the profile's budgets; `scene` calibration, the statistics carried over), then one report
# of both stages on the same episodes, from the state and through that tracker.
finetunes:
  smoke-aim:
    profile: smoke
    level: aim
    env: BucketStrikeAim-Tracker-v0
    steps: 256
    seeds: "0"
    train_args: "--ppo.learning-rate 0.0001 --n-envs 2 --ppo.n-steps 64 --ppo.batch-size 64 --eval-freq 256 --eval-episodes 1 --vec dummy"
    report_args: "--episodes 2 --error-episodes 1 --ys 0.005 --tolerance-episodes 0 --pusher-speeds 0.8"
  quick-aim:
    profile: quick
    level: aim
    env: BucketStrikeAim-Tracker-v0
    steps: 20480
    seeds: "0 1 2"
    train_args: "--ppo.learning-rate 0.0001 --n-envs 16 --eval-freq 20480 --eval-episodes 20 --vec dummy"
    report_args: "--episodes 60 --error-episodes 20 --ys 0.005 --tolerance-episodes 0 --pusher-speeds 0.8"
  full-aim:
    profile: full
    level: aim
    env: BucketStrikeAim-Tracker-v0
    steps: 81920
    seeds: "0 1 2"
    train_args: "--ppo.learning-rate 0.0001 --n-envs 16 --eval-freq 40960 --eval-episodes 30 --checkpoint-freq 40960 --vec dummy"
    report_args: "--episodes 300 --error-episodes 50 --ys 0.005 --tolerance-episodes 0"
