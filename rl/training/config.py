"""``rl train``'s arguments: the PPO hyperparameters and the run's options, checked as parsed.

Every option is checked in the dataclasses' ``__post_init__`` (tyro runs it while parsing), so a
refused value is one line and leaves no run folder behind.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

from armstrike import UserError, check_at_least, check_finite, check_range
from rl.env.config import Shaping
from rl.perception.config import EstimateNoise
from rl.perception.options import PerceptionArgs
from rl.registry import ENV_IDS, perception_config_for
from rl.vec.factory import VecKind, check_n_envs

__all__ = ["ALGOS", "DEFAULT_TIMESTEPS", "Algo", "Normalize", "OffPolicyConfig", "PPOConfig", "TrainArgs"]

Algo = Literal["ppo", "sac", "tqc"]
"""The learning algorithm: PPO (stable-baselines3; the paper's), SAC (stable-baselines3) or TQC
(sb3-contrib), the off-policy ones beyond the paper."""
ALGOS: tuple[str, ...] = ("ppo", "sac", "tqc")

Normalize = Literal["off", "obs", "obs_reward"]
"""Normalisation under SB3's ``VecNormalize``: none, the observation, or the observation and
the reward (the reward by a running estimate of the return's spread)."""


@dataclass(frozen=True)
class PPOConfig:
    """PPO hyperparameters (eq. 9-12: clipped surrogate, value loss c1, entropy bonus c2)."""

    learning_rate: float = 3.0e-4
    """Adam step size."""
    lr_schedule: Literal["constant", "linear"] = "constant"
    """The step size through the run: "constant", or "linear" from learning_rate at the start to
    0 at --total-timesteps (rl-zoo3's lin_X)."""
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
class OffPolicyConfig:
    """SAC's and TQC's hyperparameters (TQC adds its quantiles)."""

    learning_rate: float = 3.0e-4
    """Adam step size of the actor, the critics and the entropy coefficient."""
    buffer_size: int = 1_000_000
    """Replay buffer size, transitions."""
    learning_starts: int = 10_000
    """Env steps of random actions before the first update."""
    batch_size: int = 256
    """Minibatch size."""
    tau: float = 0.005
    """Soft update coefficient of the target critics."""
    gamma: float = 0.99
    """Discount factor."""
    train_freq: int = 1
    """Update every this many steps of each env."""
    gradient_steps: int = 1
    """Gradient steps per update (-1: as many as env steps were collected)."""
    ent_coef: str = "auto"
    """Entropy coefficient: "auto" (learned, SAC's default), "auto_0.1" (learned, from 0.1) or a number."""
    net_arch: tuple[int, ...] = (256, 256)
    """Hidden layer sizes of the actor and the critics."""
    log_std_init: float = -3.0
    """Initial log standard deviation of the actor (SB3's default for SAC)."""
    n_quantiles: int = 25
    """TQC: quantiles per critic."""
    top_quantiles_to_drop_per_net: int = 2
    """TQC: quantiles dropped per critic (overestimation control)."""

    def __post_init__(self) -> None:
        check_range("--sac.learning-rate", self.learning_rate, 0, low_open=True)
        check_at_least("--sac.buffer-size", self.buffer_size, 100)
        check_at_least("--sac.learning-starts", self.learning_starts, 0)
        check_at_least("--sac.batch-size", self.batch_size, 1)
        check_range("--sac.tau", self.tau, 0, 1, low_open=True)
        check_range("--sac.gamma", self.gamma, 0, 1)
        check_at_least("--sac.train-freq", self.train_freq)
        if self.gradient_steps != -1:
            check_at_least("--sac.gradient-steps", self.gradient_steps, hint="or -1: one per env step collected")
        if self.ent_coef != "auto" and not self.ent_coef.startswith("auto_"):
            try:
                check_range("--sac.ent-coef", float(self.ent_coef), 0)
            except ValueError:
                raise UserError(f"--sac.ent-coef {self.ent_coef!r}: give auto, auto_X (learned from X) or a "
                                "number") from None
        if not self.net_arch:
            raise UserError("--sac.net-arch: give at least one hidden layer size")
        for width in self.net_arch:
            check_at_least("--sac.net-arch", width)
        check_finite("--sac.log-std-init", self.log_std_init)
        check_at_least("--sac.n-quantiles", self.n_quantiles)
        check_range("--sac.top-quantiles-to-drop-per-net", self.top_quantiles_to_drop_per_net, 0,
                    self.n_quantiles - 1)

    def entropy(self) -> str | float:
        """``ent_coef`` as SB3 takes it."""
        return self.ent_coef if self.ent_coef.startswith("auto") else float(self.ent_coef)


@dataclass(frozen=True)
class TrainArgs(PerceptionArgs):
    """Train PPO (or SAC, TQC) on a BucketStrike env and write a run folder."""

    env: str = "BucketStrike-Oracle-v0"
    """Env id (one of rl.ENV_IDS)."""
    algo: Algo = "ppo"
    """The algorithm: "ppo" (the paper's; --ppo.*), "sac" or "tqc" (off-policy; --sac.*). Its
    recipe file is rl/hyperparams/ALGO.yml."""
    total_timesteps: int | None = None
    """Environment steps to train for, in all (a resumed run's earlier steps included); None:
    400,000, or with --resume the run's own total."""
    n_envs: int = 2
    """Parallel envs."""
    vec: VecKind | None = None
    """Worker processes: "pool" (oracle mode: one per env; detector mode: one per core, each
    with a chunk of the envs and its own detector, the fastest), "subproc" (one env and one
    detector per process) or "dummy" (all in this process; for tests); None: "pool", or with
    --resume the run's own."""
    seed: int = 0
    """Root seed (envs, policy initialisation)."""
    out: Path = Path("runs/ppo")
    """Run folder to create: a new or empty one.
    A run already there takes --resume or --overwrite."""
    resume: Path | None = None
    """Continue the run in this folder from its last checkpoint (its own config is used). The
    checkpoint is SB3's zip (it holds the run's counters too), loaded with SB3's PPO.load,
    which unpickles it and so runs any code inside: resume only runs you wrote."""
    overwrite: bool = False
    """Replace the earlier run of `rl train` in --out: delete everything in it first.
    Without it such a folder is refused (and one holding anything else always is)."""
    init_from: Path | None = None
    """Start from the final policy of this run folder (or from one of its checkpoints,
    RUN/checkpoints/ppo_N_steps.zip, or an exported policy's JSON, e.g. rl/models/aim_ppo_s0.json),
    for example an oracle-mode run's, to fine-tune through the
    detector, instead of a fresh one; --ppo's settings apply from here
    on, its network shape stays. The steps it had are recorded, not counted in
    --total-timesteps. The policy and its optimizer state are read from model.safetensors
    and model.json (nothing unpickled; an exported policy has no optimizer state, so Adam starts
    afresh); a model.zip without them needs --allow-pickle."""
    allow_pickle: bool = False
    """--init-from: accept a run whose model.zip has no model.json beside it (not written by
    this rl's train), loaded with SB3's PPO.load, which unpickles it and so runs any code
    inside: only for files you trust."""
    warm_start: Literal["none", "striker"] = "none"
    """"striker": before PPO learns, clone the level's scripted striker (behaviour cloning of
    --warm-start-episodes of its episodes in the training's own envs, rl.training.clone): the
    actor's mean fitted to its actions, the critic to its returns. The cloned policy is the
    run's checkpoint at step 0; its episodes' env steps are recorded (config.json's
    warm_start), not counted in --total-timesteps. A fresh PPO run only."""
    warm_start_episodes: int = 400
    """--warm-start striker: the striker's episodes to clone."""
    warm_start_updates: int = 15_000
    """--warm-start striker: minibatch steps of the fit (256 labels each)."""
    ball_y_range_m: float | None = None
    """Override the env's ball start half-range y, metres (None: the env id's)."""
    ball_x_m: float | None = None
    """Pin the ball's start x, metres (the aim level's Fig. 9 training: 0.8 with
    --ball-y-range-m 0.005; None: the level's own)."""
    action_power: float = 1.0
    """The policy's action curve (rl.vec.curve): each component a moves the tip by
    sign(a) |a|^p n, finer near zero, the same n at full scale; 1 is the paper's linear action.
    The saved policy records p and applies it wherever it is evaluated."""
    curriculum_steps: int = 0
    """A curriculum: the training resets' ranges (the ball's start, the bucket's place) grow
    from --curriculum-start of the level's, about their centres, to all of it over this many env
    steps (0: the whole level from the start). The evaluations are on the whole level."""
    curriculum_start: float = 0.25
    """With --curriculum-steps: the ranges' fraction at the first step, in (0, 1]."""
    shaping: Shaping = "paper"
    """Reward form: "paper" (section 2.4) or "line" (plus the aiming-line term; it was called
    "aim" before the aim level)."""
    no_contact_final: bool = False
    """A truncated episode without contact also pays phase 2's reward for the ball where it lies
    (RewardConfig.no_contact_final): never striking then scores no better than a strike that
    left the ball in place; off, the paper's reward, a policy may settle on hovering."""
    eval_freq: int = 25_000
    """Evaluate every this many env steps (at least --n-envs)."""
    eval_episodes: int = 40
    """Episodes per evaluation."""
    checkpoint_freq: int = 100_000
    """Checkpoint every this many env steps (at least --n-envs)."""
    recipe: str | None = None
    """Where the other options' defaults come from: None, the level's entry in
    rl/hyperparams/ppo.yml (rl.training.recipe); another level's name there (aim: its recipe
    on this level); a YAML file of the same form (`rl tune`'s best.yml); "none", the defaults
    shown without a recipe. Options given here override it."""
    noise: EstimateNoise = field(default_factory=EstimateNoise)
    """Error injected into the ball and bucket estimates while training (a per-episode bias and
    per-observation noise: a model of perception's residuals to train through in oracle mode)."""
    noise_from: Path | None = None
    """Train through the noise model in this JSON file (`rl fit-noise`'s output, a fit to a
    perception's measured residuals) instead of --noise.*, read when the run starts; config.json
    records the model it read in perception.noise."""
    noise_scale: float = 1.0
    """With --noise-from: multiply every part of the model by this (a margin for the tails that a
    fixed-length bias leaves out)."""
    normalize: Normalize = "off"
    """Normalise under VecNormalize: "off", "obs" (each observation entry by its running mean
    and spread) or "obs_reward" (and the reward by the return's spread). The statistics are
    saved with every policy (model.safetensors) and applied wherever it is evaluated."""
    obs_std_floor: float | None = None
    """With --normalize: the least spread an observation entry is scaled by (metres, or m/s for
    the ball's velocity; VecNormalize's epsilon is its square). An entry that never varies in
    training (the ball's and the bucket's height, a resting ball's velocity, the paper level's
    fixed ball) is then not blown up past the clip by perception's millimetre errors.
    None: 0.01 for a new run; a resume's or --init-from's policy keeps its own (SB3's 1e-8
    before this option). 0: SB3's 1e-8."""
    ppo: PPOConfig = field(default_factory=PPOConfig)
    """PPO hyperparameters (--algo ppo)."""
    sac: OffPolicyConfig = field(default_factory=OffPolicyConfig)
    """SAC's and TQC's hyperparameters (--algo sac, tqc)."""
    progress: bool = True
    """Show a progress bar."""

    def noise_model(self) -> EstimateNoise:
        """The estimate noise to train through: --noise-from's model times --noise-scale (read
        now, when the run starts), else --noise."""
        if self.noise_from is None:
            return self.noise
        return EstimateNoise.read(self.noise_from).scaled(self.noise_scale)

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.resume is not None and self.init_from is not None:
            raise UserError("pass --resume RUN (continue a run) or --init-from RUN (start a new one from its "
                            "policy), not both")
        if self.resume is not None and self.overwrite:
            raise UserError("pass --resume RUN (continue the run there) or --overwrite (replace the run in --out), "
                            "not both")
        if self.total_timesteps is not None:
            check_at_least("--total-timesteps", self.total_timesteps)
        check_n_envs(self.n_envs)
        check_at_least("--seed", self.seed, 0)
        if self.ball_y_range_m is not None:
            check_range("--ball-y-range-m", self.ball_y_range_m, 0)
        if self.ball_x_m is not None:
            check_finite("--ball-x-m", self.ball_x_m)
        check_range("--action-power", self.action_power, 1.0, 4.0)
        check_at_least("--curriculum-steps", self.curriculum_steps, 0, hint="or 0: no curriculum")
        check_range("--curriculum-start", self.curriculum_start, 0, 1, low_open=True)
        check_range("--noise-scale", self.noise_scale, 0, 10, low_open=True)
        if self.obs_std_floor is not None:
            check_range("--obs-std-floor", self.obs_std_floor, 0, 1, hint="metres; 0: SB3's epsilon 1e-8")
        if self.noise_scale != 1.0 and self.noise_from is None:
            raise UserError("--noise-scale scales the model of --noise-from FILE: give one, or set --noise.* itself")
        if self.noise_from is not None and self.noise.active:
            raise UserError("pass --noise-from FILE or --noise.*, not both")
        self.noise.check("--noise")
        check_at_least("--eval-freq", self.eval_freq, self.n_envs, hint="it counts env steps over all envs")
        check_at_least("--eval-episodes", self.eval_episodes)
        check_at_least("--checkpoint-freq", self.checkpoint_freq, self.n_envs,
                       hint="it counts env steps over all envs")
        check_at_least("--warm-start-episodes", self.warm_start_episodes)
        check_at_least("--warm-start-updates", self.warm_start_updates)
        if self.warm_start != "none" and (self.algo != "ppo" or self.init_from is not None):
            raise UserError("--warm-start striker starts a fresh PPO policy: drop it, or --init-from, or --algo "
                            f"{self.algo}")
        if self.algo != "ppo" and self.init_from is not None:
            raise UserError(f"--init-from starts from a PPO run's policy: --algo {self.algo} trains from scratch")
        if self.algo == "ppo" and self.ppo.n_steps * self.n_envs < 2:
            raise UserError("--ppo.n-steps x --n-envs must be at least 2 (SB3 normalises a rollout's advantages)")
        if self.env not in ENV_IDS:
            raise UserError(f"env {self.env} is not registered: use one of {', '.join(ENV_IDS)}")
        source = perception_config_for(self.env).source
        if source == "oracle":
            self.refuse_perception(f"in oracle mode ({self.env})", "drop it, or train a -Detector-v0 or -Tracker-v0 id",
                                   keep=("latency_frames",))
        elif source != "pixels" and self.pixels_px != PerceptionArgs.pixels_px:
            raise UserError(f"--pixels-px does nothing in {self.env}: it sizes a -Pixels-v0 id's frame; drop it")
        if source == "pixels":
            self.refuse_perception(f"from pixels ({self.env}: the frame itself, no detector)", "drop it",
                                   keep=("pixels_px",))
            if self.algo != "ppo":
                raise UserError(f"{self.env}: --algo {self.algo} from pixels is not supported (its actor's format "
                                "holds an MLP only): train PPO")
            if self.warm_start != "none" or self.noise_from is not None or self.noise.active:
                raise UserError(f"{self.env} shows the policy the frame itself: --warm-start, --noise-from and "
                                "--noise.* act on estimates; drop them")


DEFAULT_TIMESTEPS = 400_000
"""``--total-timesteps`` of a new run when none is given."""
