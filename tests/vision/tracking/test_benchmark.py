"""``python -m vision track-benchmark`` and the sequence reader, on a tiny rendered sequence set.

The sequences are rendered with datagen's Python API here (tests may import datagen; vision
reads them through their files only).
"""

from __future__ import annotations

import dataclasses
import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from armstrike import UserError
from tests.pictures import assert_picture
from vision.cli import main
from vision.sequences import read_episode_frames, read_sequences
from vision.tracking.episode import EpisodeTrack
from vision.tracking.metrics import summarise

RES = 64


def test_the_reader_gives_episodes_in_order_with_their_frames(tiny_sequences: Path) -> None:
    index = read_sequences(tiny_sequences, verify_hashes=True)
    assert len(index) == 2 and index.fps == 60.0 and index.resolution == RES
    for ep in index:
        assert [f["t"] for f in ep.frames] == list(range(len(ep)))
        assert ep.outcome in ("bucket", "off_table", "table")
        rgbs, masks = read_episode_frames(index, ep)
        assert rgbs.shape == (len(ep), RES, RES, 3) and masks.shape == (len(ep), RES, RES)
        assert ep.array("ball_xyz_world").shape == (len(ep), 3)


def test_a_frame_dataset_is_refused_in_one_line(tiny_dataset: Path, tmp_path: Path,
                                                capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(UserError, match="not an armstrike-sequences manifest.*render-seq"):
        read_sequences(tiny_dataset)
    assert main(["track-benchmark", "--detector", "truth", "--data", str(tiny_dataset),
                 "--out", str(tmp_path / "r")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "armstrike-sequences" in err[0]


def test_an_unfinished_or_truncated_render_is_refused(tiny_sequences: Path, tmp_path: Path) -> None:
    copy = tmp_path / "copy"
    shutil.copytree(tiny_sequences, copy)
    manifest = copy / "dataset.json"
    doc = json.loads(manifest.read_text())
    manifest.write_text(json.dumps({**doc, "status": "incomplete"}))
    with pytest.raises(UserError, match="status 'incomplete'"):
        read_sequences(copy)
    manifest.write_text(json.dumps(doc))
    meta = copy / doc["shards"][0]["meta"]
    meta.write_text("\n".join(meta.read_text().splitlines()[:-1]) + "\n")
    with pytest.raises(UserError, match="meta.jsonl: .* lines, expected"):
        read_sequences(copy)
    with pytest.raises(UserError, match="no such dataset folder"):
        read_sequences(tmp_path / "nope")


def _check_report(out: Path, episodes: int, gallery: bool = True) -> dict:
    for name in ("trajectories.png", "error_vs_time.png") + (("worst.png",) if gallery else ()):
        assert_picture(out / name)
    assert len((out / "episodes.jsonl").read_text().splitlines()) == episodes
    m = json.loads((out / "metrics.json").read_text())
    assert m["episodes"] == episodes
    assert sum(sum(row.values()) for row in m["outcome"]["confusion_true_by_judged"].values()) == episodes
    assert 0.0 <= m["outcome"]["agreement"] <= 1.0 and 0.0 <= m["continuity"]["never_lost"] <= 1.0
    cost = m["cost_ms_per_frame"]
    assert all(np.isfinite(v["median"]) and v["median"] > 0 for k, v in cost.items() if isinstance(v, dict))
    report = (out / "report.md").read_text()
    assert "Targets (issue 11)" in report and "| true \\ judged |" in report
    return m


def test_truth_mode_tracks_the_ball_on_the_table_to_a_millimetre(tiny_sequences: Path, tmp_path: Path) -> None:
    out = tmp_path / "truth"
    assert main(["track-benchmark", "--detector", "truth", "--data", str(tiny_sequences), "--out", str(out),
                 "--gallery", "2", "--threads", "1"]) == 0
    m = _check_report(out, 2)
    table = m["position_error_mm"]["table"]
    assert table["n"] > 20 and table["median"] < 3.0, table  # the geometry's floor at 64 px
    assert m["radius_error_mm"]["max"] < 2.0
    frames = [json.loads(line) for line in (out / "frames.jsonl").read_text().splitlines()]
    assert len(frames) == m["frames"] and {"xyz", "xyz_true", "phase", "regime"} <= frames[0].keys()


@pytest.mark.slow
def test_a_tiny_detector_runs_through_the_same_benchmark(tiny_run: Path, tiny_sequences: Path,
                                                         tmp_path: Path) -> None:
    out = tmp_path / "det"
    assert main(["track-benchmark", "--detector", str(tiny_run), "--data", str(tiny_sequences),
                 "--out", str(out), "--max-episodes", "1", "--batch-size", "8", "--threads", "1",
                 "--device", "cpu"]) == 0
    m = _check_report(out, 1, gallery=False)  # an untrained network may never lock a track
    assert "segmentation_and_geometry" in m["cost_ms_per_frame"]


def _track(error_mm: np.ndarray, found: np.ndarray, visible: np.ndarray, judged: str = "bucket") -> EpisodeTrack:
    n = len(error_mm)
    truth = np.column_stack([np.linspace(0.7, 0.88, n), np.zeros(n), np.zeros(n)])
    est = truth + np.column_stack([error_mm / 1000, np.zeros(n), np.zeros(n)])
    return EpisodeTrack(
        episode=0, outcome="bucket", judged=judged, xyz_true=truth, v_true=np.zeros((n, 3)), xyz=est,
        v=np.zeros((n, 3)), xyz_plane=truth, has_state=np.ones(n, bool), found=found, predicted=~found,
        regime=["table"] * n, phase=["rolling"] * n, phase_physical=["rolling"] * n, visible=visible,
        radius_m=0.025, radius_true=0.025, bucket_xy=np.array([1.05, 0.0]), bucket_true_xy=np.array([1.05, 0.0]),
        uv_true=np.zeros((n, 2)), update_ms=np.full(n, 0.1))


def test_a_wrong_estimate_and_a_lost_stretch_show_in_the_figures() -> None:
    n = 40
    err, found, vis = np.full(n, 0.5), np.ones(n, bool), np.ones(n, bool)
    good = summarise([_track(err, found, vis)])
    assert good["targets"]["never_lost"]["met"] and good["position_error_mm"]["rolling"]["max"] == pytest.approx(0.5)
    err[10] = 120.0  # one frame 12 cm off: the max and the episode's summary say so
    found[20:23] = False  # three visible frames without a measurement: lost
    bad_track = _track(err, found, vis, judged="off_table")
    bad = summarise([bad_track])
    assert bad["position_error_mm"]["rolling"]["max"] == pytest.approx(120.0)
    assert bad_track.summary()["worst_t"] == 10 and bad_track.lost
    assert not bad["targets"]["never_lost"]["met"] and not bad["targets"]["outcome_agreement"]["met"]
    assert bad["outcome"]["confusion_true_by_judged"]["bucket"]["off_table"] == 1
    vis[21] = False  # the run is broken by a frame where the ball is hidden: not lost
    assert not _track(err, found, vis).lost


def test_an_episode_never_tracked_does_not_count_as_agreeing() -> None:
    n = 20
    tracked = _track(np.full(n, 0.5), np.ones(n, bool), np.ones(n, bool))
    blind = dataclasses.replace(tracked, episode=1, has_state=np.zeros(n, bool))  # judged right, by default
    m = summarise([tracked, blind])
    assert m["outcome"]["agreement"] == 0.5 and m["outcome"]["untracked_episodes"] == [1]


def test_the_blur_target_counts_only_rolling_frames_at_0_8_to_1_2_mps() -> None:
    n = 30
    track = _track(np.full(n, 0.5), np.ones(n, bool), np.ones(n, bool))
    track.v_true[:, 1] = np.linspace(0.5, 1.5, n)  # a ball speeding up across the band
    track.xyz[track.v_true[:, 1] > 1.0, 0] += 0.002  # 2 mm worse above 1 m/s
    m = summarise([track])
    band = m["position_error_mm"]["rolling_0.8-1.2mps"]
    speed = track.v_true[:, 1]
    assert band["frames"] == int(((speed >= 0.8) & (speed <= 1.2)).sum()) < n
    assert m["targets"]["fast_rolling_median_mm"]["value"] == pytest.approx(band["median"])
    assert band["max"] == pytest.approx(2.5)


@pytest.mark.slow
def test_the_fast_path_sees_windows_once_locked_and_tracks_as_well(tiny_sequences: Path, tmp_path: Path) -> None:
    full, fast = tmp_path / "full", tmp_path / "fast"
    common = ["track-benchmark", "--detector", "truth", "--data", str(tiny_sequences), "--threads", "1"]
    assert main([*common, "--out", str(full)]) == 0
    assert main([*common, "--out", str(fast), "--window-px", "32"]) == 0
    a, b = (json.loads((p / "metrics.json").read_text()) for p in (full, fast))
    assert a["window"]["windowed_share"] == 0.0 and b["window"]["windowed_share"] > 0.5
    assert "window_segmentation_and_geometry" in b["cost_ms_per_frame"]
    # true masks cut to the window: the same silhouettes, so the same track where it matters
    assert b["position_error_mm"]["table"]["median"] == pytest.approx(a["position_error_mm"]["table"]["median"], abs=0.3)
    assert b["outcome"]["agreement"] == a["outcome"]["agreement"]
    assert "The fast path" in (fast / "report.md").read_text()
    assert main([*common, "--out", str(fast), "--window-detector", str(tmp_path)]) == 2  # truth has no windows net


def test_the_trackers_config_reads_the_datasets_contacts(tiny_sequences: Path) -> None:
    from vision.tracking.manifest import tracker_config_from_manifest

    doc = json.loads((tiny_sequences / "dataset.json").read_text())
    scene = doc["config"]["scene"]
    cfg = tracker_config_from_manifest(doc)
    ball, table, bucket = scene["ball"], scene["table"], scene["bucket"]
    assert cfg.slide_decel_mps2 == pytest.approx(ball["lateral_friction"] * table["lateral_friction"] * 9.81)
    assert cfg.rim_restitution == pytest.approx(ball["restitution"] * bucket["restitution"])
    scene["ball"] = ball | {"lateral_friction": 0.2}
    assert tracker_config_from_manifest(doc).rim_friction == pytest.approx(0.2 * bucket["lateral_friction"])


def test_airborne_frames_are_split_at_the_first_contact_with_the_bucket() -> None:
    from vision.tracking.episode import after_bucket_contact

    fps, g, n = 60.0, 9.81, 12
    v = np.tile([1.0, 0.0, 0.0], (n, 1))
    v[:, 2] = -g * np.arange(n) / fps  # free flight
    xyz = np.column_stack([0.9 + np.arange(n) / fps, np.zeros(n), np.zeros(n)])
    bucket = np.array([1.05, 0.0])
    assert not after_bucket_contact(xyz, v, bucket, fps, g).any()
    bounced = v.copy()
    bounced[7:, 0] = -0.3  # off the rim at frame 7 (x = 1.017 m, near the bucket)
    assert after_bucket_contact(xyz, bounced, bucket, fps, g).tolist() == [False] * 7 + [True] * 5
    far = v.copy()
    far[2:, 0] = 0.8  # a change at x = 0.93 m: the table's edge, not the bucket
    assert not after_bucket_contact(xyz, far, bucket, fps, g).any()
