"""``rl train``'s arguments: the PPO hyperparameters and the run's options, checked as parsed.

Every option is checked in the dataclasses' ``__post_init__`` (tyro runs it while parsing), so a
refused value is one line and leaves no run folder behind.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from armstrike import UserError, check_at_least, check_choice, check_finite, check_range
from rl.env.config import Shaping
from rl.registry import ENV_IDS, env_config_for
from rl.vec.factory import VecKind

__all__ = ["DEFAULT_TIMESTEPS", "PPOConfig", "TrainArgs"]


@dataclass(frozen=True)
class PPOConfig:
    """PPO hyperparameters (eq. 9-12: clipped surrogate, value loss c1, entropy bonus c2)."""

    learning_rate: float = 3.0e-4
    """Adam step size."""
    n_steps: int = 512
    """Steps per env between two updates."""
    batch_size: int = 256
    """Minibatch size."""
    n_epochs: int = 10
    """Passes over each rollout."""
    gamma: float = 0.99
    """Discount factor."""
    gae_lambda: float = 0.95
    """GAE lambda."""
    clip_range: float = 0.2
    """epsilon of eq. 10."""
    vf_coef: float = 0.5
    """c1 of eq. 9."""
    ent_coef: float = 0.0
    """c2 of eq. 12."""
    max_grad_norm: float = 0.5
    """Gradient clipping."""
    net_arch: tuple[int, ...] = (128, 128)
    """Hidden layer sizes of the policy and the value networks."""
    log_std_init: float = -0.5
    """Initial log standard deviation of the Gaussian policy."""

    def __post_init__(self) -> None:
        check_range("--ppo.learning-rate", self.learning_rate, 0, low_open=True)
        check_at_least("--ppo.n-steps", self.n_steps)
        check_at_least("--ppo.batch-size", self.batch_size, 2, hint="SB3 normalises advantages per minibatch")
        check_at_least("--ppo.n-epochs", self.n_epochs)
        check_range("--ppo.gamma", self.gamma, 0, 1)
        check_range("--ppo.gae-lambda", self.gae_lambda, 0, 1)
        check_range("--ppo.clip-range", self.clip_range, 0, low_open=True)
        check_range("--ppo.vf-coef", self.vf_coef, 0)
        check_range("--ppo.ent-coef", self.ent_coef, 0)
        check_range("--ppo.max-grad-norm", self.max_grad_norm, 0, low_open=True)
        if not self.net_arch:
            raise UserError("--ppo.net-arch: give at least one hidden layer size")
        for width in self.net_arch:
            check_at_least("--ppo.net-arch", width)
        check_finite("--ppo.log-std-init", self.log_std_init)


@dataclass(frozen=True)
class TrainArgs:
    """Train PPO on a BucketStrike env and write a run folder."""

    env: str = "BucketStrike-Oracle-v0"
    """Env id (one of rl.ENV_IDS)."""
    detector: str | None = None
    """Detector for detector-mode envs: a vision checkpoint or "colour" (the built-in stand-in)."""
    total_timesteps: int | None = None
    """Environment steps to train for, in all (a resumed run's earlier steps included); None:
    400,000, or with --resume the run's own total."""
    n_envs: int = 2
    """Parallel envs."""
    vec: VecKind = "pool"
    """Worker processes: "pool" (oracle mode: one per env; detector mode: one per core, each
    with a chunk of the envs and its own detector, the fastest), "subproc" (one env and one
    detector per process) or "dummy" (all in this process; for tests)."""
    seed: int = 0
    """Root seed (envs, policy initialisation)."""
    out: Path = Path("runs/ppo")
    """Run folder to create."""
    resume: Path | None = None
    """Continue the run in this folder from its last checkpoint (its own config is used). The
    checkpoint is SB3's zip (it holds the run's counters too), loaded with SB3's PPO.load,
    which unpickles it and so runs any code inside: resume only runs you wrote."""
    init_from: Path | None = None
    """Start from the final policy of this run folder (for example an oracle-mode run, to
    fine-tune through the detector) instead of a fresh one; --ppo's settings apply from here
    on, its network shape stays. The steps it had are recorded, not counted in
    --total-timesteps. The policy and its optimizer state are read from model.safetensors
    and model.json (nothing unpickled); a model.zip without them needs --allow-pickle."""
    allow_pickle: bool = False
    """--init-from: accept a run whose model.zip has no model.json beside it (not written by
    this rl's train), loaded with SB3's PPO.load, which unpickles it and so runs any code
    inside: only for files you trust."""
    ball_y_range_m: float | None = None
    """Override the env's ball start half-range y, metres (None: the env id's)."""
    ball_x_m: float | None = None
    """Pin the ball's start x, metres (the aim level's Fig. 9 training: 0.8 with
    --ball-y-range-m 0.005; None: the level's own)."""
    shaping: Shaping = "paper"
    """Reward form: "paper" (section 2.4) or "line" (plus the aiming-line term; it was called
    "aim" before the aim level)."""
    detect_every: int = 1
    """Detector mode: detect at every reset and every k-th step (1: every step, the paper's)."""
    latency_frames: int = 0
    """Perception latency: 1 gives each observation the estimate from the previous frame."""
    appearance: str | None = None
    """Detector mode's look at reset: a preset of sim.randomization ("none", "light", "full":
    textures, light, camera pose and FOV, distractors) or a JSON config file; None: the
    detector's own training-set config (from its checkpoint; "none" for --detector colour)."""
    eval_freq: int = 25_000
    """Evaluate every this many env steps (at least --n-envs)."""
    eval_episodes: int = 40
    """Episodes per evaluation."""
    checkpoint_freq: int = 100_000
    """Checkpoint every this many env steps (at least --n-envs)."""
    ppo: PPOConfig = field(default_factory=PPOConfig)
    """PPO hyperparameters."""
    progress: bool = True
    """Show a progress bar."""

    def __post_init__(self) -> None:
        if self.resume is not None and self.init_from is not None:
            raise UserError("pass --resume RUN (continue a run) or --init-from RUN (start a new one from its "
                            "policy), not both")
        if self.total_timesteps is not None:
            check_at_least("--total-timesteps", self.total_timesteps)
        check_at_least("--n-envs", self.n_envs)
        check_at_least("--seed", self.seed, 0)
        if self.ball_y_range_m is not None:
            check_range("--ball-y-range-m", self.ball_y_range_m, 0)
        if self.ball_x_m is not None:
            check_finite("--ball-x-m", self.ball_x_m)
        check_at_least("--detect-every", self.detect_every)
        check_choice("--latency-frames", self.latency_frames, (0, 1))
        check_at_least("--eval-freq", self.eval_freq, self.n_envs, hint="it counts env steps over all envs")
        check_at_least("--eval-episodes", self.eval_episodes)
        check_at_least("--checkpoint-freq", self.checkpoint_freq, self.n_envs,
                       hint="it counts env steps over all envs")
        if self.ppo.n_steps * self.n_envs < 2:
            raise UserError("--ppo.n-steps x --n-envs must be at least 2 (SB3 normalises a rollout's advantages)")
        if self.env not in ENV_IDS:
            raise UserError(f"env {self.env} is not registered: use one of {', '.join(ENV_IDS)}")
        if env_config_for(self.env).source == "oracle":
            for option, value, default in (("--detector", self.detector, None),
                                           ("--appearance", self.appearance, None),
                                           ("--detect-every", self.detect_every, 1)):
                if value != default:
                    raise UserError(f"{option} does nothing in oracle mode ({self.env}): drop it, or train a "
                                    "-Detector-v0 or -Tracker-v0 id")


DEFAULT_TIMESTEPS = 400_000
"""``--total-timesteps`` of a new run when none is given."""
