"""``python -m rl train`` in-process: a few hundred PPO steps, resume, --init-from, the run folder."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from armstrike import output_lock
from rl.cli import main
from rl.policies import save_policy
from rl.training import callbacks
from rl.training.config import OffPolicyConfig, PPOConfig, TrainArgs
from rl.training.envs import evaluates
from rl.training.run import learning_curve
from tests.pictures import assert_picture

TINY_PPO = ["--ppo.n-steps", "64", "--ppo.batch-size", "64", "--ppo.n-epochs", "2", "--ppo.net-arch", "16", "16"]


def _train(out: Path, *extra: str) -> int:
    return main(["train", "--out", str(out), "--total-timesteps", "256", "--n-envs", "2", "--vec", "dummy",
                 "--eval-freq", "128", "--eval-episodes", "2", "--checkpoint-freq", "128",
                 "--no-progress", *TINY_PPO, *extra])


@pytest.mark.slow
def test_train_resume_and_evaluate_write_a_self_describing_run(tmp_path: Path) -> None:
    run = tmp_path / "run"
    assert _train(run) == 0
    cfg = json.loads((run / "config.json").read_text(), parse_constant=lambda c: pytest.fail(f"{c} in config.json"))
    assert cfg["timesteps"] == 256 and cfg["seed"] == 0 and cfg["env_id"] == "BucketStrike-Oracle-v0"
    assert cfg["args"]["ppo"]["n_steps"] == 64 and cfg["wall_time_s"] > 0
    for name in ("model.zip", "best_model.zip", "episodes.csv", "evaluations.npz"):
        assert (run / name).is_file(), name
    for name in ("model", "best_model", "checkpoints/ppo_128_steps", "checkpoints/ppo_256_steps"):
        for suffix in (".zip", ".json", ".safetensors"):  # each policy also without pickle
            assert (run / name).with_suffix(suffix).is_file(), name + suffix
    assert list((run / "tb").rglob("events.out.tfevents.*"))

    import numpy as np

    before = np.load(run / "evaluations.npz")["timesteps"].tolist()
    assert before == [128, 256]
    assert main(["train", "--resume", str(run), "--total-timesteps", "512", "--vec", "dummy",
                 "--no-progress"]) == 0
    assert json.loads((run / "config.json").read_text())["timesteps"] == 512
    # the resumed part adds to the evaluation curve instead of starting it again
    assert np.load(run / "evaluations.npz")["timesteps"].tolist() == [128, 256, 384, 512]
    # without --total-timesteps a resumed run keeps its own total (not the 400k default), and
    # without --vec its own workers (not the pool's one process per env)
    assert main(["train", "--resume", str(run), "--no-progress"]) == 0
    cfg = json.loads((run / "config.json").read_text())
    assert cfg["timesteps"] == 512 and cfg["args"]["total_timesteps"] == 512 and cfg["args"]["vec"] == "dummy"

    out = tmp_path / "eval"
    assert main(["evaluate", "--policy", str(run), "--episodes", "3", "--ys", "0.005", "0.1",
                 "--n-envs", "2", "--detector", "colour", "--looks", "full", "--out", str(out),
                 "--no-progress"]) == 0
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["appearance"] == "full"  # as asked, not the colour stand-in's own "none"
    pusher = next(k for k in metrics["results"] if k.startswith("no-aim pusher"))
    assert set(metrics["results"]) == {"ppo (oracle)", "ppo (detector)", "striker (oracle)",
                                       "striker (detector)", "random (oracle)", pusher}
    assert len(metrics["pusher_speeds"]) == 3 and pusher in metrics["pusher_speeds"]
    row = metrics["results"]["striker (oracle)"][0]
    assert row["episodes"] == 3 and row["success_rate"] == 1.0 and 0 < row["ci_low"] < 1
    assert len(metrics["gap_points"]) == 2
    for name in ("fig8_training.png", "fig9_success_vs_y.png", "fig10_11_trajectories.png", "rollout.gif"):
        assert_picture(out / name)
    assert "striker (oracle)" in (out / "report.md").read_text()


@pytest.mark.slow
def test_train_in_detector_mode_with_subprocess_workers(tmp_path: Path) -> None:
    run = tmp_path / "det"
    assert main(["train", "--env", "BucketStrike-Detector-v0", "--detector", "colour", "--out", str(run),
                 "--total-timesteps", "128", "--n-envs", "2", "--eval-freq", "1000", "--no-progress",
                 *TINY_PPO]) == 0
    assert (run / "model.zip").is_file()
    cfg = json.loads((run / "config.json").read_text())
    assert cfg["perception"]["source"] == "detector" and "source" not in cfg["env_config"]
    assert cfg["looks"]["from"] == "none" and cfg["looks"]["config"]["max_distractors"] == 0  # the stand-in's
    seen = cfg["perception_steps"]  # every step read a full frame: detector mode, detect_every 1
    assert seen == {"steps": cfg["timesteps"], "windowed": 0, "full_frames": cfg["timesteps"]}


def test_train_through_the_tracker_counts_its_windowed_steps(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    run = tmp_path / "trk"
    assert main(["train", "--env", "BucketStrikeAim-Tracker-v0", "--detector", "colour", "--out", str(run),
                 "--total-timesteps", "128", "--n-envs", "2", "--vec", "dummy", "--eval-freq", "1000",
                 "--no-progress", *TINY_PPO]) == 0
    seen = json.loads((run / "config.json").read_text())["perception_steps"]
    assert seen["steps"] == 128 and seen["windowed"] > 0 and seen["windowed"] + seen["full_frames"] == 128
    assert f"{100 * seen['windowed'] / 128:.0f} % of them windowed" in capsys.readouterr().out


def _mark_bias(run: Path) -> None:
    """Give ``run``'s final policy an action bias of 0.4, which no fresh start could have."""
    import torch
    from stable_baselines3 import PPO

    marked = PPO.load(run / "model.zip", device="cpu")
    with torch.no_grad():
        marked.policy.action_net.bias.fill_(0.4)
    marked.save(run / "model.zip")
    save_policy(marked, run / "model.zip", 1.0)


@pytest.mark.slow
def test_init_from_starts_a_detector_mode_run_from_an_oracle_policy(tmp_path: Path) -> None:
    from stable_baselines3 import PPO

    oracle = tmp_path / "oracle"
    assert _train(oracle) == 0
    _mark_bias(oracle)
    run = tmp_path / "tuned"
    assert _train(run, "--env", "BucketStrike-Detector-v0", "--detector", "colour",
                  "--init-from", str(oracle), "--ppo.n-steps", "32") == 0
    cfg = json.loads((run / "config.json").read_text())
    assert cfg["init_from"] == str(oracle) and cfg["init_timesteps"] == 256
    assert cfg["timesteps"] == 256 and cfg["perception"]["source"] == "detector"
    tuned = PPO.load(run / "model.zip", device="cpu")
    assert tuned.n_steps == 32  # --ppo applies from the start on
    bias = tuned.policy.action_net.bias.detach()
    assert bool(((bias - 0.4).abs() < 0.1).all()) and not bool((bias == 0.4).all())  # started there, trained


@pytest.mark.slow
def test_init_from_an_exported_policy_starts_from_its_weights_with_a_fresh_optimizer(tmp_path: Path) -> None:
    """A shipped policy (rl export, rl/models/) has no Adam state: its weights and the steps of its
    whole chain carry over, and Adam starts afresh."""
    import torch
    from stable_baselines3 import PPO

    source = tmp_path / "source"
    assert _train(source) == 0
    _mark_bias(source)
    exported = tmp_path / "shipped" / "tiny_ppo.json"
    assert main(["export", "--policy", str(source), "--out", str(exported)]) == 0
    run = tmp_path / "tuned"
    assert _train(run, "--init-from", str(exported), "--ppo.learning-rate", "1e-12") == 0
    cfg = json.loads((run / "config.json").read_text())
    assert cfg["init_from"] == str(exported) and cfg["init_timesteps"] == 256
    a = PPO.load(source / "model.zip", device="cpu").policy.state_dict()
    b = PPO.load(run / "model.zip", device="cpu").policy.state_dict()
    assert all(torch.allclose(a[k], b[k], atol=1e-6) for k in a)  # started there (a step of 1e-12)
    assert bool((b["action_net.bias"] - 0.4).abs().max() < 1e-6)


@pytest.mark.slow
def test_init_from_the_safetensors_trains_as_from_the_unpickled_zip(tmp_path: Path) -> None:
    """The weights, Adam's state and the counters come back as PPO.load brings them: the same run."""
    import shutil

    import torch
    from stable_baselines3 import PPO

    source, pickled = tmp_path / "source", tmp_path / "pickled"
    assert _train(source) == 0
    shutil.copytree(source, pickled)
    for name in ("model.json", "model.safetensors"):
        (pickled / name).unlink()
    runs = {"safetensors": [], "zip": ["--allow-pickle"]}
    for name, extra in runs.items():
        assert _train(tmp_path / name, "--init-from", str(source if name == "safetensors" else pickled),
                      *extra) == 0
    a, b = (PPO.load(tmp_path / name / "model.zip", device="cpu").policy.state_dict() for name in runs)
    assert all(torch.equal(a[k], b[k]) for k in a) and a.keys() == b.keys()
    assert (tmp_path / "safetensors" / "episodes.csv").read_bytes() == (tmp_path / "zip" / "episodes.csv").read_bytes()


def test_a_corrupt_run_config_is_one_error_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    run = tmp_path / "run"
    run.mkdir()
    (run / "config.json").write_text('{"args": {"env": ')
    assert main(["train", "--resume", str(run)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "config.json" in err[0] and "not valid JSON" in err[0]


@pytest.mark.slow
def test_a_resume_that_dies_keeps_what_the_run_recorded_of_its_past(tmp_path: Path, monkeypatch) -> None:  # noqa: ANN001
    from stable_baselines3 import PPO

    run = tmp_path / "run"
    assert _train(run) == 0
    before = json.loads((run / "config.json").read_text())

    def killed(self, *args, **kwargs):  # noqa: ANN001, ANN002, ANN003, ANN202
        raise KeyboardInterrupt

    monkeypatch.setattr(PPO, "learn", killed)
    assert main(["train", "--resume", str(run), "--total-timesteps", "512", "--vec", "dummy",
                 "--no-progress"]) != 0  # interrupted (run_cli turns ^C into an exit status)
    after = json.loads((run / "config.json").read_text())
    assert after["timesteps"] == before["timesteps"] == 256
    assert after["wall_time_s"] == pytest.approx(before["wall_time_s"])
    assert after["args"]["total_timesteps"] == 512  # what it was asked to go on to


def test_a_run_killed_after_a_checkpoint_records_its_time_to_it(tmp_path: Path, monkeypatch) -> None:  # noqa: ANN001
    init = callbacks.Checkpoint.__init__

    def dies_after_saving(self, *args, on_save=None, **kwargs):  # noqa: ANN001, ANN002, ANN003, ANN202
        def save_then_die(steps: int) -> None:
            on_save(steps)
            raise KeyboardInterrupt

        init(self, *args, on_save=save_then_die, **kwargs)

    monkeypatch.setattr(callbacks.Checkpoint, "__init__", dies_after_saving)
    run = tmp_path / "run"
    assert _train(run) != 0  # killed at its first checkpoint
    cfg = json.loads((run / "config.json").read_text())
    assert cfg["timesteps"] == 128 and cfg["wall_time_s"] > 0  # a resume adds its own time to this


def test_the_learning_curve_drops_what_a_resume_from_an_earlier_checkpoint_undid(tmp_path: Path) -> None:
    # steps 0-150k logged, killed, resumed from the 100k checkpoint: 100k-150k was a dead branch
    rows = [(t, 0) for t in range(10_000, 150_001, 10_000)] + [(t, 1) for t in range(105_000, 200_000, 10_000)]
    (tmp_path / "episodes.csv").write_text("timestep,reward,success,length\n"
                                           + "".join(f"{t},0.0,{s},125\n" for t, s in rows))
    c = learning_curve(tmp_path, bin_steps=100_000)
    assert c["steps"] == [50_000.0, 150_000.0] and c["last_step"] == 195_000
    assert c["train_success"] == [0.0, 10 / 11]  # 100k's episode, then the resumed part: 110k-150k are gone
    assert c["eval_steps"] == []  # no evaluations.npz


def test_a_fine_tuned_runs_curve_follows_its_starting_runs(tmp_path: Path) -> None:
    def run(folder: Path, rows: list[tuple[int, int]], cfg: dict) -> None:
        folder.mkdir()
        (folder / "episodes.csv").write_text("timestep,reward,success,length\n"
                                             + "".join(f"{t},0.0,{s},125\n" for t, s in rows))
        (folder / "config.json").write_text(json.dumps(cfg))

    run(tmp_path / "base", [(t, 0) for t in range(10_000, 200_000, 10_000)], {})
    run(tmp_path / "tuned", [(t, 1) for t in range(10_000, 100_001, 10_000)],
        {"init_from": str(tmp_path / "base"), "init_timesteps": 200_000})
    c = learning_curve(tmp_path / "tuned", bin_steps=100_000)
    assert c["steps"] == [50_000.0, 150_000.0, 250_000.0, 350_000.0] and c["init_steps"] == 200_000
    assert c["train_success"] == [0.0, 0.0, 1.0, 1.0] and c["last_step"] == 300_000
    run(tmp_path / "again", [(t, 1) for t in range(10_000, 100_001, 10_000)],  # from tuned's 50k checkpoint
        {"init_from": str(tmp_path / "tuned" / "checkpoints" / "ppo_50000_steps.zip"), "init_timesteps": 250_000})
    c = learning_curve(tmp_path / "again", bin_steps=100_000)
    assert c["steps"] == [50_000.0, 150_000.0, 250_000.0, 300_000.0, 400_000.0] and c["last_step"] == 350_000
    assert c["starts"] == [200_000, 250_000]
    (tmp_path / "base").rename(tmp_path / "gone")  # the starting run is gone: the tuning's own, after its steps
    c = learning_curve(tmp_path / "tuned", bin_steps=100_000)
    assert c["steps"] == [250_000.0, 350_000.0] and c["last_step"] == 300_000


def test_a_run_folder_another_live_writer_holds_is_refused_in_one_line(tmp_path: Path,
                                                                        capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "run"
    with output_lock(out):  # this process stands for a live `rl train` on the same folder
        assert main(["train", "--total-timesteps", "64", "--n-envs", "2", "--ppo.n-steps", "32",
                     "--ppo.batch-size", "32", "--eval-freq", "64", "--eval-episodes", "1", "--no-progress",
                     "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "pid" in err[0] and not (out / "config.json").exists()


@pytest.mark.parametrize("before", ["an empty folder", "another env's run"])
def test_a_new_run_goes_into_an_empty_folder_or_replaces_a_run_with_overwrite(before: str, tmp_path: Path) -> None:
    from tests.rl.test_bad_input import TINY_TRAIN, old_run

    out = tmp_path / "run"
    if before == "an empty folder":
        out.mkdir()
        extra = []
    else:
        old_run(out, "BucketStrikeAim-Oracle-v0")
        (out / "tb" / "ppo_1").mkdir(parents=True)
        (out / "tb" / "ppo_1" / "events.out.tfevents.old").write_bytes(b"old")
        extra = ["--overwrite"]
    assert main([*TINY_TRAIN, "--checkpoint-freq", "64", "--out", str(out), *extra]) == 0
    assert json.loads((out / "config.json").read_text())["env_id"] == "BucketStrike-Oracle-v0"
    assert sorted(p.name for p in (out / "checkpoints").glob("*.zip")) == ["ppo_64_steps.zip"]
    assert [p.name for p in (out / "tb").iterdir()] == ["ppo_1"]
    assert not (out / "tb" / "ppo_1" / "events.out.tfevents.old").exists()
    log = (out / "episodes.csv").read_text()
    assert log.startswith("timestep,") and "128,-1.0,0,64" not in log  # the old run's episodes: gone, not appended to


def test_config_json_records_the_commit_the_run_started_at(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """A commit made while a run trains (or warms up) is not the code the run runs."""
    from rl.training import train as train_module

    run = tmp_path / "run"
    monkeypatch.setattr(train_module, "commit", lambda: "made-meanwhile" if run.exists() else "started-at")
    assert _train(run) == 0
    assert json.loads((tmp_path / "run" / "config.json").read_text())["commit"] == "started-at"


def test_an_evaluation_env_is_made_only_where_an_evaluation_falls_in_the_run(tmp_path: Path, monkeypatch) -> None:  # noqa: ANN001
    # PPO steps 2 envs x 64 steps a rollout: 256 steps are 128 calls, 200 steps still two rollouts
    args = TrainArgs(n_envs=2, eval_freq=256, ppo=PPOConfig(n_steps=64, batch_size=64))
    assert evaluates(args, 256) and evaluates(args, 200) and not evaluates(args, 128) and not evaluates(args, 0)
    assert not evaluates(TrainArgs(n_envs=2, eval_freq=100_000), 2048)
    sac = TrainArgs(algo="sac", n_envs=2, eval_freq=200, sac=OffPolicyConfig(train_freq=4))
    assert evaluates(sac, 194) and not evaluates(sac, 190)  # 97 calls run as 100: the 100th evaluates

    made: list[int] = []
    real = callbacks.KeptEval.__init__

    def counted(self, *a, **kw):  # noqa: ANN001, ANN002, ANN003, ANN202
        made.append(1)
        real(self, *a, **kw)

    monkeypatch.setattr(callbacks.KeptEval, "__init__", counted)
    run = tmp_path / "run"
    assert main(["train", "--out", str(run), "--total-timesteps", "128", "--n-envs", "2", "--vec", "dummy",
                 "--eval-freq", "100000", "--checkpoint-freq", "128", "--no-progress", *TINY_PPO]) == 0
    assert not made and not (run / "evaluations.npz").exists() and (run / "model.safetensors").is_file()
    assert _train(tmp_path / "evaluated") == 0 and made == [1]
    assert (tmp_path / "evaluated" / "evaluations.npz").is_file()
