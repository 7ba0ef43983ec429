"""A PPO policy warm-started from the level's scripted striker (``rl train --warm-start striker``):
behaviour cloning, before PPO learns.

The striker reads only the observation (:mod:`rl.policies.aim_striker`), so it acts in the
training's own vector env, perceived or not. Its episodes are rolled out there (under the
run's :class:`VecNormalize`, whose statistics they start, and its action curve); then the
actor's mean is fitted to the striker's actions (mean squared error, in the policy's own
action space: the inverse of its action curve) and the critic to the discounted returns of
those episodes, so that PPO starts from a critic that knows the cloned policy's values. The
policy's spread (``log_std``) keeps its initial value: PPO's exploration.

DAgger (rolling the clone out and having the striker label what it saw) is not offered: on
the ``aim`` level each round of it made the clone worse. The striker's phase lives in the
observation (its commanded target, in the lag slot), and on the clone's own states its labels
are ones it never produces itself.

The rollouts' env steps are recorded apart from PPO's (``config.json``'s ``warm_start``), so a
report can say what the warm start cost.
"""

from __future__ import annotations

import logging
import time
from pathlib import Path
from typing import Any

import numpy as np

from armstrike import progress as progress_bar
from rl.policies.aim_striker import LandingModel
from rl.registry import scripted_for
from rl.training.callbacks import save_checkpoint

__all__ = ["clone_striker", "inverse_curve", "warm_start"]

log = logging.getLogger(__name__)


def inverse_curve(action: np.ndarray, power: float) -> np.ndarray:
    """The policy action that :func:`rl.policies.action_curve.action_curve` with ``power`` turns
    into ``action`` (clipped to [-1, 1])."""
    a = np.clip(np.asarray(action, np.float32), -1.0, 1.0)
    if power == 1.0:
        return a
    return (np.sign(a) * np.abs(a) ** (1.0 / power)).astype(np.float32)


def _returns(rewards: np.ndarray, dones: np.ndarray, gamma: float) -> np.ndarray:
    """Discounted returns ``(T, N)`` of rewards ``(T, N)``; an episode's last step (terminal or
    truncated) ends its sum."""
    g = np.zeros_like(rewards)
    running = np.zeros(rewards.shape[1], np.float64)
    for t in range(len(rewards) - 1, -1, -1):
        running = rewards[t] + gamma * running * (1.0 - dones[t])
        g[t] = running
    return g


def _rollout(venv: Any, vn: Any, striker: Any, episodes: int, power: float, gamma: float,
             bar: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray, int, float]:
    """Roll the striker out for ``episodes`` episodes over ``venv`` (``vn``: its VecNormalize,
    or None): every step's raw
    observation, its action in policy space and the step's discounted return (the return PPO's
    critic will see: scaled as VecNormalize scales rewards, when it does); the env steps taken
    and the episodes' success rate. Steps after an env's last finished episode are dropped
    (their returns are unknown)."""
    n = venv.num_envs
    obs = venv.reset()
    raw_obs, labels, rewards, dones = [], [], [], []
    finished, successes = 0, 0
    last_done = np.full(n, -1)
    while finished < episodes:
        raw = vn.get_original_obs() if vn is not None else obs
        label = inverse_curve(striker.predict(raw)[0], power)
        obs, reward, done, infos = venv.step(label)
        raw_obs.append(np.asarray(raw, np.float32))
        labels.append(label)
        rewards.append(np.asarray(vn.get_original_reward() if vn is not None else reward, np.float64))
        dones.append(done.astype(np.float64))
        for i in np.flatnonzero(done):
            last_done[i] = len(dones) - 1
            finished += 1
            successes += int(bool(infos[i].get("is_success")))
            if bar is not None:
                bar.update(1)
    g = _returns(np.stack(rewards), np.stack(dones), gamma)
    if vn is not None and vn.norm_reward:
        g = g / np.sqrt(vn.ret_rms.var + vn.epsilon)
    keep = np.arange(len(dones))[:, None] <= last_done[None, :]  # (T, N): inside a finished episode
    return (np.stack(raw_obs)[keep], np.stack(labels)[keep], g[keep].astype(np.float32), len(dones) * n,
            successes / max(finished, 1))


def _fit(policy: Any, obs: np.ndarray, labels: np.ndarray, returns: np.ndarray, updates: int, batch_size: int,
         lr: float, seed: int) -> tuple[float, float]:
    """Fit the actor's mean to ``labels`` and the critic to ``returns`` (normalised ``obs``) in
    ``updates`` minibatch steps (Adam, the step size decayed to zero on a cosine); the mean
    losses (actor, critic) of the last tenth of them."""
    import torch

    gen = torch.Generator().manual_seed(seed)
    x, y, g = (torch.as_tensor(a) for a in (obs, labels, returns))
    params = [p for name, p in policy.named_parameters() if name != "log_std"]
    opt = torch.optim.Adam(params, lr=lr)
    sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, T_max=max(updates, 1))
    policy.set_training_mode(True)
    tail = max(updates // 10, 1)
    sums = np.zeros(2)
    done = 0
    while done < updates:
        order = torch.randperm(len(x), generator=gen)
        for start in range(0, len(x), batch_size):
            if done == updates:
                break
            idx = order[start:start + batch_size]
            latent_pi, latent_vf = policy.mlp_extractor(policy.extract_features(x[idx]))
            la = torch.nn.functional.mse_loss(policy.action_net(latent_pi), y[idx])
            lv = torch.nn.functional.mse_loss(policy.value_net(latent_vf).squeeze(-1), g[idx])
            opt.zero_grad()
            (la + 0.5 * lv).backward()
            opt.step()
            sched.step()
            done += 1
            if done > updates - tail:
                sums += (la.item(), lv.item())
    policy.set_training_mode(False)
    a_loss, v_loss = sums / tail
    return float(a_loss), float(v_loss)


def clone_striker(model: Any, venv: Any, spec: Any, *, action_power: float, episodes: int, updates: int, seed: int,
                  batch_size: int = 256, lr: float = 1e-3, progress: bool = False) -> dict[str, Any]:
    """Warm-start ``model``'s policy (a fresh SB3 PPO) from the striker of ``spec``'s level over
    ``venv`` (the training's vector env of ``spec``, under its VecNormalize and action curve).

    Args:
        action_power: the action curve ``venv`` applies (``rl train --action-power``).
        episodes: the striker's episodes to clone.
        updates: minibatch steps of the fit.
        seed: seeds the fit's minibatch order.

    Returns:
        What it did, for ``config.json``: episodes, env steps, labels, the striker's success
        rate over them, the fit's final losses and the wall time.
    """
    t0 = time.perf_counter()
    striker = scripted_for(spec.task.name)[0](spec.config.robot.action_scale_m, spec.scene.physics.control_dt_s,
                                              LandingModel.load(), spec.task.layout)
    power, vn = float(action_power), model.get_vec_normalize_env()
    bar = progress_bar(total=episodes, desc="warm start", unit="ep", disable=not progress)
    try:
        obs, labels, returns, steps, success = _rollout(venv, vn, striker, episodes, power, float(model.gamma), bar)
    finally:
        bar.close()
    x = vn.normalize_obs(obs).astype(np.float32) if vn is not None else obs
    actor_mse, critic_mse = _fit(model.policy, x, labels, returns, updates, batch_size, lr, seed)
    report = {"policy": "striker", "episodes": episodes, "env_steps": steps, "labels": int(len(x)),
              "striker_success_rate": success, "updates": updates, "actor_mse": actor_mse, "critic_mse": critic_mse,
              "wall_s": round(time.perf_counter() - t0, 1)}
    log.info("warm start: %d striker episodes (%.1f %% success), %d labels, actor MSE %.3g, critic MSE %.3g",
             episodes, 100 * success, len(x), actor_mse, critic_mse)
    return report


def warm_start(args: Any, model: Any, venv: Any, spec: Any, out: Path) -> dict[str, Any]:
    """``rl train --warm-start striker``: clone the striker into ``model`` and write it as the
    run's checkpoint at step 0 (``checkpoints/ppo_0_steps.zip``: evaluable, and where a resume
    killed before the first checkpoint goes on from); what :func:`clone_striker` reports."""
    report = clone_striker(model, venv, spec, action_power=args.action_power, episodes=args.warm_start_episodes,
                           updates=args.warm_start_updates, seed=args.seed, progress=args.progress)
    (out / "checkpoints").mkdir(exist_ok=True)
    save_checkpoint(model, out / "checkpoints" / "ppo_0_steps.zip", args.action_power)
    return report
