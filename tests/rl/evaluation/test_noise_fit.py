"""``python -m rl fit-noise`` and ``rl train --noise-from``: the fit recovers a known model, the
file trains a run that records the model, and bad files and options get one line."""

from __future__ import annotations

import json
from dataclasses import asdict, fields
from pathlib import Path

import numpy as np
import pytest

from armstrike import UserError
from rl.cli import main
from rl.evaluation import noise_fit
from rl.evaluation.noise_fit import QUANTILES, by_tip_distance, fit_residuals, observation_weights
from rl.perception.config import NOISE_MAX_M, EstimateNoise
from rl.training.config import TrainArgs


def test_the_fit_recovers_a_known_bias_and_sigma() -> None:
    rng = np.random.default_rng(0)
    bias, sigma = 0.002, 0.0005
    angles = rng.uniform(0, 2 * np.pi, 400)
    episodes = [bias * np.array([np.cos(a), np.sin(a)]) + rng.normal(0, sigma, (30, 2)) for a in angles]
    got_bias, got_sigma, summary = fit_residuals([*episodes, np.zeros((0, 2))])  # a miss is skipped
    assert got_bias == pytest.approx(bias, rel=0.02)
    rms = [np.sqrt(np.mean(np.sum(e**2, axis=1))) * 1e3 for e in episodes]  # indices count the empty one too
    assert [w["episode"] for w in summary["worst_episodes"]] == list(np.argsort(rms)[::-1][:5])
    assert summary["worst_episodes"][0]["rms_mm"] == pytest.approx(max(rms))
    assert got_sigma == pytest.approx(sigma, rel=0.03)
    assert summary["episodes"] == 400 and summary["observations"] == 12_000
    assert summary["episode_bias_mm"]["median"] == pytest.approx(2.0, rel=0.03)
    bias_q, jitter_q = summary["bias_quantiles_m"], summary["jitter_quantiles_m"]
    assert len(bias_q) == len(jitter_q) == QUANTILES and np.all(np.diff(jitter_q) >= 0)
    assert bias_q[50] == pytest.approx(bias, rel=0.05)  # every episode's offset is about that long
    assert jitter_q[50] == pytest.approx(sigma * np.sqrt(2 * np.log(2)), rel=0.05)  # the Rayleigh median
    assert jitter_q[-1] == pytest.approx(np.max(np.linalg.norm(np.concatenate(
        [e - e.mean(axis=0) for e in episodes]), axis=1)), abs=1e-6)  # the largest, kept


def test_weighing_episodes_keeps_one_long_episode_from_ruling_the_fit() -> None:
    rng = np.random.default_rng(1)
    short = [rng.normal(0, 0.0005, (20, 2)) for _ in range(30)]
    long = rng.normal(0, 0.005, (2000, 2))  # a hovering striker's episode, read badly throughout
    episodes = [*short, long]
    spread = [e - e.mean(axis=0) for e in episodes]
    _, pooled, by_obs = fit_residuals(episodes)
    bias, even, by_ep = fit_residuals(episodes, "episode")
    assert pooled == pytest.approx(np.sqrt(np.mean(np.concatenate(spread) ** 2)))
    assert even == pytest.approx(np.sqrt(np.mean([np.mean(d**2) for d in spread])))  # each episode once
    assert pooled > 0.004 and even < 0.0012 and bias == fit_residuals(episodes)[0]  # the bias is per episode already
    assert by_obs["weigh"] == "observation" and by_ep["weigh"] == "episode"
    assert by_ep["residual_mm"]["p95"] < 2.0 < by_obs["residual_mm"]["p95"]
    assert by_ep["residual_mm"]["max"] == by_obs["residual_mm"]["max"]  # the largest is kept either way
    assert by_ep["jitter_quantiles_m"][50] < by_obs["jitter_quantiles_m"][50] / 3
    assert by_ep["worst_episodes"][0] == by_obs["worst_episodes"][0]
    assert by_ep["worst_episodes"][0]["episode"] == 30 and by_ep["worst_episodes"][0]["observations"] == 2000
    assert by_ep["episode_observations"] == {"median": 20.0, "max": 2000}
    w = observation_weights([20, 2000], "episode")
    assert w.shape == (2020,) and w[:20].sum() == pytest.approx(1.0) and w[20:].sum() == pytest.approx(1.0)
    assert observation_weights([20, 2000], "observation") is None
    rows = by_tip_distance(np.concatenate(episodes), np.full(2600, 0.2), observation_weights(
        [len(e) for e in episodes], "episode"))
    assert rows[-1]["p95_mm"] == pytest.approx(by_ep["residual_mm"]["p95"])


def test_the_residuals_by_the_tips_distance_fall_in_their_bins() -> None:
    residuals = np.array([[0.001, 0.0], [0.0, 0.002], [0.003, 0.004], [0.0, 0.0]])
    rows = by_tip_distance(residuals, np.array([0.01, 0.02, 0.2, 0.07]))
    assert [r["observations"] for r in rows] == [2, 0, 1, 1]
    assert rows[0]["max_mm"] == pytest.approx(2.0) and rows[0]["median_mm"] == pytest.approx(1.5)
    assert rows[3]["to_m"] is None and rows[3]["max_mm"] == pytest.approx(5.0) and "p95_mm" not in rows[1]


def test_the_fit_refuses_an_object_seen_in_fewer_than_two_episodes() -> None:
    with pytest.raises(UserError, match="found the object in 1 of 3 episodes"):
        fit_residuals([np.zeros((4, 2)), np.zeros((0, 2)), np.zeros((0, 2))])


@pytest.mark.slow
def test_fit_noise_writes_a_model_that_rl_train_trains_through(tmp_path: Path, capsys) -> None:  # noqa: ANN001
    model = tmp_path / "new" / "noise.json"  # its folder made
    assert main(["fit-noise", "--detector", "colour", "--episodes", "2", "--no-progress", "--out", str(model)]) == 0
    d = json.loads(model.read_text())
    assert set(d["noise"]) == {f.name for f in fields(EstimateNoise)}  # the tails too
    assert len(d["noise"]["ball_bias_quantiles_m"]) == QUANTILES and "bias_quantiles_m" not in d["ball"]
    assert d["ball"]["episodes"] == 2 and d["cpu"] and d["command"].startswith("python -m rl fit-noise")
    assert d["perception"]["calibration"] == "scene" and 0 <= d["striker_success_rate"] <= 1
    assert sum(r["observations"] for r in d["ball"]["by_tip_distance"]) == d["ball"]["observations"]
    assert "wrote" in capsys.readouterr().out

    run = tmp_path / "run"
    assert main(["train", "--env", "BucketStrikeAim-Oracle-v0", "--noise-from", str(model), "--noise-scale", "1.5",
                 "--total-timesteps", "64",
                 "--n-envs", "1", "--vec", "dummy", "--eval-freq", "64", "--eval-episodes", "1", "--checkpoint-freq",
                 "64", "--ppo.n-steps", "64", "--ppo.batch-size", "32", "--ppo.n-epochs", "1", "--ppo.net-arch", "8",
                 "--no-progress", "--out", str(run)]) == 0
    cfg = json.loads((run / "config.json").read_text())
    scaled = asdict(EstimateNoise(**d["noise"]).scaled(1.5))
    scaled = {k: list(v) if isinstance(v, tuple) else v for k, v in scaled.items()}  # as JSON has them
    assert cfg["perception"]["noise"] == scaled and cfg["args"]["noise_scale"] == 1.5
    assert cfg["args"]["noise_from"] == str(model)
    assert main(["train", "--resume", str(run), "--total-timesteps", "128", "--vec", "dummy", "--no-progress"]) == 0
    assert json.loads((run / "config.json").read_text())["args"]["noise"] == scaled  # a resume keeps it
    # fine-tuning another run's policy through the model (--init-from rebuilds the args)
    tuned = tmp_path / "tuned"
    assert main(["train", "--env", "BucketStrikeAim-Oracle-v0", "--init-from", str(run), "--noise-from", str(model),
                 "--total-timesteps", "64", "--n-envs", "1", "--vec", "dummy", "--eval-freq", "64", "--eval-episodes",
                 "1", "--checkpoint-freq", "64", "--ppo.n-steps", "64", "--ppo.batch-size", "32", "--ppo.n-epochs",
                 "1", "--no-progress", "--out", str(tuned)]) == 0
    cfg = json.loads((tuned / "config.json").read_text())
    assert cfg["perception"]["noise"] == d["noise"] and cfg["init_timesteps"] == 128
    # and from a checkpoint of that fine-tuning: the chain's steps all count
    again = tmp_path / "again"
    assert main(["train", "--env", "BucketStrikeAim-Oracle-v0", "--init-from", str(tuned / "checkpoints" /
                 "ppo_64_steps.zip"), "--total-timesteps", "64", "--n-envs", "1", "--vec", "dummy", "--eval-freq",
                 "64", "--eval-episodes", "1", "--ppo.n-steps", "64", "--ppo.batch-size", "32", "--ppo.n-epochs",
                 "1", "--no-progress", "--out", str(again)]) == 0
    assert json.loads((again / "config.json").read_text())["init_timesteps"] == 64 + 128


@pytest.mark.parametrize(("content", "needle"), [
    (None, "fit one with `python -m rl fit-noise`"),
    ("[1, 2]", 'no "noise" entry'),
    ('{"noise": {"ball_bias_m": 0.001, "colour": 1}}', "does not fit"),
    ('{"noise": {"ball_bias_m": -0.001}}', "noise.ball_bias_m = -0.001"),
    ('{"noise": {"ball_sigma_m": "1"}}', "give metres in [0, 0.1]"),
    ('{"noise": {"ball_bias_quantiles_m": [0.002, 0.001]}}', "ascending order"),
    ('{"noise": {"bucket_jitter_quantiles_m": 0.001}}', "does not fit"),
])
def test_a_bad_noise_file_gets_one_line(tmp_path: Path, capsys, content: str | None, needle: str) -> None:  # noqa: ANN001
    path = tmp_path / "noise.json"
    if content is not None:
        path.write_text(content)
    with pytest.raises(UserError, match="noise"):
        EstimateNoise.read(path)
    TrainArgs(env="BucketStrikeAim-Oracle-v0", noise_from=path)  # read when the run starts, not when parsed
    assert main(["train", "--env", "BucketStrikeAim-Oracle-v0", "--noise-from", str(path), "--no-progress",
                 "--out", str(tmp_path / "run")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and needle in err[0], err
    assert not (tmp_path / "run").exists()


def test_noise_scale_multiplies_the_model_it_reads(tmp_path: Path, capsys) -> None:  # noqa: ANN001
    path = tmp_path / "noise.json"
    path.write_text(json.dumps({"noise": {"ball_bias_m": 0.001, "bucket_sigma_m": 0.0004}}))
    args = TrainArgs(env="BucketStrikeAim-Oracle-v0", noise_from=path, noise_scale=3.0)
    assert args.noise_model() == EstimateNoise(ball_bias_m=0.003, bucket_sigma_m=0.0012)
    assert main(["train", "--env", "BucketStrikeAim-Oracle-v0", "--noise-scale", "2", "--out",
                 str(tmp_path / "run")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--noise-scale scales the model of --noise-from" in err[0], err


def test_noise_from_and_noise_options_are_one_or_the_other(tmp_path: Path, capsys) -> None:  # noqa: ANN001
    path = tmp_path / "noise.json"
    path.write_text(json.dumps({"noise": {"ball_bias_m": 0.001}}))
    assert main(["train", "--env", "BucketStrikeAim-Oracle-v0", "--noise-from", str(path), "--noise.ball-sigma-m",
                 "0.001", "--out", str(tmp_path / "run")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "not both" in err[0], err


@pytest.mark.slow
def test_no_tails_fits_the_figures_alone(tmp_path: Path) -> None:
    model = tmp_path / "noise.json"
    assert main(["fit-noise", "--detector", "colour", "--episodes", "2", "--no-tails", "--no-progress",
                 "--out", str(model)]) == 0
    d = json.loads(model.read_text())
    assert set(d["noise"]) == {"ball_bias_m", "ball_sigma_m", "bucket_bias_m", "bucket_sigma_m"}
    assert d["command"].endswith("--no-tails") and d["ball"]["weigh"] == "observation"


def test_weigh_episode_is_recorded_with_the_command_that_reproduces_it(tmp_path: Path, capsys) -> None:  # noqa: ANN001
    model = tmp_path / "noise.json"
    assert main(["fit-noise", "--detector", "colour", "--episodes", "2", "--weigh", "episode", "--no-progress",
                 "--out", str(model)]) == 0
    d = json.loads(model.read_text())
    assert d["ball"]["weigh"] == d["bucket"]["weigh"] == "episode"
    assert d["command"].endswith("--weigh episode") and "each episode weighs the same" in capsys.readouterr().out
    assert {w["seed"] for w in d["ball"]["worst_episodes"]} <= {60_000, 60_001}


@pytest.mark.parametrize(("argv", "needle"), [
    (["--source", "radar"], "--source"),
    (["--episodes", "1"], "the bias is a spread over episodes"),
    (["--level", "Nowhere"], "--level Nowhere: no such level"),
    (["--level", "rolling"], "no id BucketStrikeRolling-Detector-v0"),
    (["--out", "x.txt"], "give a .json file"),
    (["--weigh", "median"], "--weigh"),
])
def test_fit_noise_refuses_bad_options_in_one_line(tmp_path: Path, capsys, argv: list[str], needle: str) -> None:  # noqa: ANN001
    assert main(["fit-noise", "--detector", "colour", "--out", str(tmp_path / "n.json"), *argv]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and needle in err[0], err
    assert not (tmp_path / "n.json").exists()


def _fake_episodes(ball_residual_m: float):  # noqa: ANN202
    """``_episodes`` of 20 quiet episodes and one with a misread of ``ball_residual_m`` (tips 0.2 m away)."""
    rng = np.random.default_rng(2)

    def episodes(args):  # noqa: ANN001, ANN202
        balls = [rng.normal(0, 0.0005, (25, 2)) for _ in range(20)]
        balls[3][7] = (ball_residual_m, 0.0)
        return balls, [np.full(25, 0.2) for _ in balls], [rng.normal(0, 0.001, (25, 2)) for _ in balls], 20
    return episodes


def test_a_gross_misread_in_the_tails_is_kept_at_the_bound_and_the_model_trains(
        tmp_path: Path, capsys, monkeypatch) -> None:  # noqa: ANN001
    monkeypatch.setattr(noise_fit, "_episodes", _fake_episodes(0.23))
    model = tmp_path / "noise.json"
    assert main(["fit-noise", "--detector", "colour", "--episodes", "20", "--out", str(model)]) == 0
    d = json.loads(model.read_text())
    assert d["noise"]["ball_jitter_quantiles_m"][-1] == NOISE_MAX_M and d["ball"]["jitter_quantiles_clipped"] == 1
    assert d["ball"]["residual_mm"]["max"] > 200  # the summary keeps what was measured
    assert d["ball"]["worst_episodes"][0]["seed"] == 60_003
    assert "1 of its tails' quantiles were over 0.1 m" in capsys.readouterr().out
    assert EstimateNoise.read(model).ball_jitter_quantiles_m[-1] == NOISE_MAX_M  # rl train reads it


def test_a_gaussian_figure_past_the_bound_writes_nothing_and_says_so_in_one_line(
        tmp_path: Path, capsys, monkeypatch) -> None:  # noqa: ANN001
    monkeypatch.setattr(noise_fit, "_episodes", _fake_episodes(5.0))  # sigma about 0.5 m
    model = tmp_path / "noise.json"
    assert main(["fit-noise", "--detector", "colour", "--episodes", "20", "--no-tails", "--out", str(model)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "the fit.ball_sigma_m" in err[0] and "nothing written" in err[0], err
    assert not model.exists()
