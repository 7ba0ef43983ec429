"""The network's runtimes: OpenVINO's fp32 and int8 beside torch, the int8 gate, and the
measured, cached pick of ``backend="auto"``."""

from __future__ import annotations

import json
import math
import shutil
from pathlib import Path

import numpy as np
import pytest

from armstrike import UserError

pytest.importorskip("openvino")


def _candidates(folder: Path) -> tuple[list[str], list[str]]:
    """:func:`vision.runtime.candidates` of a checkpoint folder, its weights hashed and checked."""
    from vision.hashing import checkpoint_weights_sha256
    from vision.runtime import candidates

    return candidates(folder, checkpoint_weights_sha256(folder))


def _errors(ball: tuple[float, float], bucket: tuple[float, float]) -> dict:
    return {"ball_mm": {"median": ball[0], "p95": ball[1]}, "bucket_mm": {"median": bucket[0], "p95": bucket[1]}}


def test_the_gate_bounds_each_median_and_p95_either_side_of_fp32() -> None:
    from vision.runtime import GATE_MEDIAN_MM, GATE_P95_MM, gate

    fp32 = _errors((0.50, 2.00), (1.00, 3.00))
    ok, excess = gate(fp32, _errors((0.50 + GATE_MEDIAN_MM - 1e-9, 2.0 + GATE_P95_MM - 1e-9), (0.95, 2.8)))
    assert ok and excess["bucket_median"] == pytest.approx(-0.05)
    for other in (_errors((0.61, 2.0), (1.0, 3.0)), _errors((0.5, 2.31), (1.0, 3.0)),
                  _errors((0.5, 2.0), (1.11, 3.0)), _errors((0.5, 2.0), (1.0, 3.31)),
                  _errors((0.39, 2.0), (1.0, 3.0)), _errors((0.5, 2.0), (1.0, 2.69))):  # far better is no pass
        assert not gate(fp32, other)[0]
    assert not gate(fp32, _errors((math.nan, 2.0), (1.0, 3.0)))[0]  # nothing found is no pass


@pytest.mark.slow
def test_openvino_gives_the_torch_masks(tiny_run: Path, tiny_dataset: Path, tmp_path: Path) -> None:
    from vision.data import load_arrays, read_dataset
    from vision.detector import Detector

    run = Path(shutil.copytree(tiny_run, tmp_path / "run"))
    rgbs, _ = load_arrays(read_dataset(tiny_dataset))
    ref = Detector.load(run, device="cpu", bf16=False, freeze=False)
    ov = Detector.load(run, device="cpu", backend="openvino")
    assert ov.backend == "openvino" and ov.network.precision == "fp32"
    labels_ref, prob_ref = ref.segment(rgbs)
    labels_ov, prob_ov = ov.segment(rgbs)
    assert np.mean(labels_ov == labels_ref) > 0.9995  # only float near-ties may flip
    assert np.abs(prob_ov - prob_ref).max() < 1e-3
    win_ref, _ = ref.segment_windows(rgbs[:3, :32, :32])  # windows: another shape, the same network
    win_ov, _ = ov.segment_windows(rgbs[:3, :32, :32])
    assert np.mean(win_ov == win_ref) > 0.999


def test_openvino_leaves_its_thread_unpinned(tiny_run: Path, tmp_path: Path) -> None:
    """Each env worker compiles its own network: pinned, the workers' threads all landed on
    the same core (detector mode ran at 30 env steps/s in int8 against 49 unpinned)."""
    from vision.detector import Detector

    ov = Detector.load(Path(shutil.copytree(tiny_run, tmp_path / "run")), device="cpu", backend="openvino")
    assert ov.network.compiled.get_property("ENABLE_CPU_PINNING") is False


@pytest.mark.slow
def test_quantize_writes_an_int8_network_and_its_gate_record(tiny_run: Path, tiny_dataset: Path,
                                                            tmp_path: Path) -> None:
    from vision.cli import main
    from vision.detector import Detector
    from vision.hashing import weights_sha256

    run = Path(shutil.copytree(tiny_run, tmp_path / "run"))
    assert main(["quantize", "--detector", str(run), "--calibration-data", str(tiny_dataset),
                 "--data", str(tiny_dataset), "--calibration-frames", "6"]) == 0
    record = json.loads((run / "best" / "int8" / "int8.json").read_text())
    assert record["weights_sha256"] == weights_sha256(run / "best" / "model.safetensors")
    assert record["calibration"]["frames"] == 6 and record["held_out"]["frames"] == 16
    assert set(record["excess_mm"]) == {"ball_median", "ball_p95", "bucket_median", "bucket_p95"}
    assert not list((run / "best").glob(".int8*"))  # no temporary folder left
    det = Detector.load(run, device="cpu", backend="openvino-int8")
    labels, _ = det.segment(np.zeros((1, 64, 64, 3), np.uint8))
    assert labels.shape == (1, 64, 64) and det.network.precision == "int8"
    # auto considers int8 exactly where the record admits it
    record["admitted"] = True
    (run / "best" / "int8" / "int8.json").write_text(json.dumps(record))
    assert "openvino-int8" in _candidates(run / "best")[0]
    record["admitted"] = False
    (run / "best" / "int8" / "int8.json").write_text(json.dumps(record))
    names, why = _candidates(run / "best")
    assert "openvino-int8" not in names and any("failed the accuracy gate" in w for w in why)


@pytest.mark.slow
def test_auto_measures_once_and_reuses_its_decision(tiny_run: Path) -> None:
    from vision.autotune import pick_runtime
    from vision.runtime import RUNTIMES

    first = pick_runtime(tiny_run, (32, 32), batch=2, budget_s=0.05)
    assert first.runtime in RUNTIMES and not first.cached
    assert first.runtime == min(first.ms, key=first.ms.__getitem__)
    assert set(first.ms) >= {"torch", "openvino"} and first.reason.startswith(f"runtime auto: {first.runtime}")
    again = pick_runtime(tiny_run, (32, 32), batch=2, budget_s=0.05)
    assert again.cached and again.runtime == first.runtime and again.ms == first.ms
    other = pick_runtime(tiny_run, (64, 64), batch=2, budget_s=0.05)  # another input: measured anew
    assert not other.cached


@pytest.mark.slow
def test_a_perceiving_spec_names_the_runtime_it_runs(tiny_run: Path) -> None:
    from rl.spec import resolve_runtimes, resolve_spec
    from vision.runtime import RUNTIMES

    auto = resolve_spec("BucketStrike-Detector-v0", str(tiny_run)).detector  # "auto", measured and named
    assert auto is not None and auto.backend in RUNTIMES
    named = resolve_spec("BucketStrike-Detector-v0", str(tiny_run), detector_backend="openvino")
    assert named.detector is not None and named.detector.backend == "openvino"
    assert resolve_runtimes(named) is named


@pytest.mark.parametrize("argv, what", [
    (["--crop", "33"], "--crop"), (["--calibration-frames", "0"], "--calibration-frames")])
def test_quantize_bad_options_are_one_line_and_exit_2(argv: list[str], what: str, tiny_run: Path,
                                                      tiny_dataset: Path, capsys: pytest.CaptureFixture) -> None:
    from vision.cli import main

    code = main(["quantize", "--detector", str(tiny_run), "--calibration-data", str(tiny_dataset),
                 "--data", str(tiny_dataset), *argv])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and what in err[-1]


@pytest.mark.slow
def test_rl_bench_prints_the_runtime_it_ran(tiny_run: Path, tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    from rl.cli import main
    from vision.runtime import RUNTIMES

    assert main(["bench", "--detector", str(tiny_run), "--steps", "50", "--detector-steps", "8", "--n-envs", "2",
                 "--vec", "dummy", "--backends", "auto", "openvino", "--out", str(tmp_path / "b")]) == 0
    lines = [x for x in capsys.readouterr().out.splitlines() if x.startswith("detector mode")]
    figures = json.loads((tmp_path / "b" / "bench.json").read_text())
    picked = figures["runtimes"]["detector_auto"]["detector"]
    assert picked in RUNTIMES and figures["runtimes"]["detector_openvino"] == {"detector": "openvino"}
    assert len(lines) == 2 and f"({picked})" in lines[0] and "(openvino)" in lines[1]


@pytest.fixture(scope="module")
def quantized_run(tiny_run: Path, tiny_dataset: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A copy of the tiny run, quantised once by ``python -m vision quantize`` (both int8
    networks; treat as read-only, copy it to change it)."""
    from vision.cli import main

    run = Path(shutil.copytree(tiny_run, tmp_path_factory.mktemp("quantized") / "run"))
    assert main(["quantize", "--detector", str(run), "--calibration-data", str(tiny_dataset),
                 "--data", str(tiny_dataset), "--calibration-frames", "6", "--threads", "1"]) == 0
    return run


@pytest.mark.slow
def test_quantize_writes_an_onnxruntime_int8_network_and_its_gate_entry(quantized_run: Path, tmp_path: Path) -> None:
    from vision.hashing import weights_sha256

    best = quantized_run / "best"
    record = json.loads((best / "int8" / "int8.json").read_text())
    entry = record["onnxruntime-int8"]
    assert (best / "int8" / entry["file"]).is_file() and (best / "int8" / "model.xml").is_file()  # one unit
    assert entry["weights_sha256"] == weights_sha256(best / "model.safetensors")
    assert set(entry["excess_mm"]) == {"ball_median", "ball_p95", "bucket_median", "bucket_p95"}
    assert isinstance(entry["admitted"], bool) and entry["quantiser"]["format"] == "QDQ"
    assert record["held_out"]["frames"] == 16 and record["int8"] is not None  # OpenVINO's verdict, as before
    assert not [p.name for p in best.iterdir() if p.name.startswith(".")]  # no temporary folder left
    run = Path(shutil.copytree(quantized_run, tmp_path / "run"))
    path = run / "best" / "int8" / "int8.json"
    for admitted in (True, False):  # auto considers it exactly where its own verdict admits it
        record["admitted"], record["onnxruntime-int8"]["admitted"] = not admitted, admitted
        path.write_text(json.dumps(record))
        names, why = _candidates(run / "best")
        assert ("onnxruntime-int8" in names) == admitted and ("openvino-int8" in names) == (not admitted)
    assert any(w.startswith("onnxruntime-int8: ") and "failed the accuracy gate" in w for w in why)
    del record["onnxruntime-int8"]  # a record written before there was an ORT int8 network
    record["admitted"] = True
    path.write_text(json.dumps(record))
    names, why = _candidates(run / "best")
    assert "onnxruntime-int8" not in names and "openvino-int8" in names
    assert any(w.startswith("onnxruntime-int8: no int8 network") for w in why)


def _other_int8_network(path: Path) -> None:
    """Change the int8 network file ``path`` into another network's that still loads and keeps
    the weights' label: OpenVINO's weights (model.bin) a byte changed, or the QDQ network's
    first float tensor negated."""
    if path.suffix == ".bin":
        data = path.read_bytes()
        path.write_bytes(data[:-1] + bytes([data[-1] ^ 0xFF]))
        return
    import onnx
    from onnx import numpy_helper

    proto = onnx.load(str(path))
    init = next(i for i in proto.graph.initializer if i.data_type == onnx.TensorProto.FLOAT and i.dims)
    init.CopyFrom(numpy_helper.from_array(-numpy_helper.to_array(init) - 1, init.name))
    onnx.save(proto, str(path))


@pytest.mark.slow
@pytest.mark.parametrize("runtime, name", [("openvino-int8", "model.bin"), ("onnxruntime-int8", "model_qdq.onnx")])
def test_an_int8_network_runs_only_with_the_files_its_record_names(runtime: str, name: str, tiny_run: Path,
                                                                   quantized_run: Path, tmp_path: Path) -> None:
    """int8.json names each int8 file by its SHA-256: another network put in its place, the
    weights' label it carries intact, is refused (quantise again), and so is a network of
    other weights, and so is an int8 folder whose record names no files (written before records
    did: its weights' label is all it has)."""
    from safetensors.torch import load_file, save_file

    from tests.vision.conftest import rehash
    from vision.detector import Detector

    with pytest.raises(UserError, match=r"no (onnxruntime-)?int8 network"):
        Detector.load(tiny_run, device="cpu", backend=runtime)
    run = Path(shutil.copytree(quantized_run, tmp_path / "run"))
    best, record_path = run / "best", run / "best" / "int8" / "int8.json"
    record = json.loads(record_path.read_text())
    assert set(record["files"]) == {"model.xml", "model.bin", "model_qdq.onnx"}
    record["admitted"] = record["onnxruntime-int8"]["admitted"] = True
    record_path.write_text(json.dumps(record))
    assert runtime in _candidates(best)[0]
    path = best / "int8" / name
    genuine = path.read_bytes()
    _other_int8_network(path)
    with pytest.raises(UserError, match=f"{name} is not the file int8.json names") as info:
        Detector.load(run, device="cpu", backend=runtime)
    assert "python -m vision quantize" in str(info.value) and "\n" not in str(info.value)
    names, why = _candidates(best)
    assert runtime not in names and any(w.startswith(f"{runtime}: ") and "is not the file" in w for w in why)
    path.write_bytes(genuine)
    assert Detector.load(run, device="cpu", backend=runtime).network.precision == "int8"
    old = {k: v for k, v in record.items() if k != "files"}  # a record written before records named the files
    record_path.write_text(json.dumps(old))
    with pytest.raises(UserError, match="names no files' hashes"):
        Detector.load(run, device="cpu", backend=runtime)
    names, why = _candidates(best)
    assert runtime not in names and any(w.startswith(f"{runtime}: ") and "quantise again" in w for w in why)

    record_path.write_text(json.dumps(record))
    weights = best / "model.safetensors"
    save_file({k: -v for k, v in load_file(weights).items()}, weights)
    rehash(best)  # the checkpoint trained again: its int8 networks are of other weights
    with pytest.raises(UserError, match="quantised from other weights"):
        Detector.load(run, device="cpu", backend=runtime)
    assert runtime not in _candidates(best)[0]


def test_onnxruntime_int8_gives_masks_close_to_fp32(quantized_run: Path, tiny_dataset: Path) -> None:
    from vision.data import load_arrays, read_dataset
    from vision.detector import Detector

    rgbs, _ = load_arrays(read_dataset(tiny_dataset))
    ref = Detector.load(quantized_run, device="cpu", bf16=False, freeze=False)
    q = Detector.load(quantized_run, device="cpu", backend="onnxruntime-int8", threads=1)
    assert q.backend == "onnxruntime-int8" and q.network.precision == "int8"
    assert q.network.session.get_session_options().intra_op_num_threads == 1  # as the other runtimes
    labels_ref, prob_ref = ref.segment(rgbs)
    labels_q, prob_q = q.segment(rgbs)
    assert np.mean(labels_q == labels_ref) > 0.98  # int8 rounding flips more near-ties than fp32's (0.992 here)
    assert np.abs(prob_q - prob_ref).mean() < 0.02  # 0.002 here
    # windows: another shape, the same file. Not compared: calibrated on whole 64 px frames, the
    # 2-epoch network's 32 px windows leave those ranges and both int8 runtimes flip half their labels
    assert q.segment_windows(rgbs[:3, :32, :32])[0].shape == (3, 32, 32)


def test_an_onnxruntime_int8_network_missing_or_of_other_weights_is_refused(tiny_run: Path, quantized_run: Path,
                                                                            tmp_path: Path) -> None:
    from safetensors.torch import load_file, save_file

    from tests.vision.conftest import rehash
    from vision.detector import Detector

    bare = Path(shutil.copytree(tiny_run, tmp_path / "bare"))
    with pytest.raises(UserError, match="no onnxruntime-int8 network .*python -m vision quantize"):
        Detector.load(bare, device="cpu", backend="onnxruntime-int8")
    run = Path(shutil.copytree(quantized_run, tmp_path / "run"))
    record = json.loads((run / "best" / "int8" / "int8.json").read_text())
    record["onnxruntime-int8"]["admitted"] = True
    (run / "best" / "int8" / "int8.json").write_text(json.dumps(record))
    assert "onnxruntime-int8" in _candidates(run / "best")[0]
    weights = run / "best" / "model.safetensors"
    save_file({k: -v for k, v in load_file(weights).items()}, weights)  # other weights: negated
    rehash(run / "best")  # the checkpoint trained again
    with pytest.raises(UserError, match="quantised from other weights.*python -m vision quantize"):
        Detector.load(run, device="cpu", backend="onnxruntime-int8")
    names, why = _candidates(run / "best")
    assert "onnxruntime-int8" not in names and any("onnxruntime-int8: its int8 network is of other weights" in w
                                                   for w in why)


@pytest.mark.slow
def test_quantize_makes_one_int8_network_alone_and_a_failed_one_is_one_line(
        tiny_run: Path, tiny_dataset: Path, tmp_path: Path, capsys: pytest.CaptureFixture,
        monkeypatch: pytest.MonkeyPatch) -> None:
    import vision.quantize
    from vision.cli import main

    run = Path(shutil.copytree(tiny_run, tmp_path / "run"))
    argv = ["quantize", "--detector", str(run), "--calibration-data", str(tiny_dataset), "--data", str(tiny_dataset),
            "--calibration-frames", "4", "--max-frames", "4"]

    def broken(*args: object, **kwargs: object) -> None:
        raise RuntimeError("[ONNXRuntimeError] : 1 : FAIL : a node it cannot quantise\nmore lines")

    monkeypatch.setattr(vision.quantize, "quantize_qdq", broken)
    assert main(argv) == 2
    err = capsys.readouterr().err
    line = err.strip().splitlines()[-1]  # after the progress bars
    assert "Traceback" not in err and "more lines" not in err
    assert line.count("onnxruntime-int8") == 1 and "a node it cannot quantise" in line and "--runtimes openvino-int8" in line
    assert not (run / "best" / "int8").exists()
    assert main([*argv, "--runtimes", "openvino-int8"]) == 0
    record = json.loads((run / "best" / "int8" / "int8.json").read_text())
    assert "onnxruntime-int8" not in record and not (run / "best" / "int8" / "model_qdq.onnx").exists()
    assert "onnxruntime-int8" not in _candidates(run / "best")[0]


@pytest.mark.slow
def test_compare_runtimes_times_each_runtime_in_turns(tiny_run: Path, tiny_dataset: Path, tmp_path: Path,
                                                      capsys: pytest.CaptureFixture) -> None:
    """``vision benchmark --runtimes`` gives each runtime's cost on this CPU beside its errors."""
    from vision.quantize import compare_runtimes

    run = Path(shutil.copytree(tiny_run, tmp_path / "run"))
    doc = compare_runtimes(run, tiny_dataset, ("onnxruntime", "openvino"), max_frames=4, threads=1, time_batch=2,
                           budget_s=0.01)
    timing = doc["timing"]
    assert set(timing["ms_per_call"]) == {"torch fp32", "onnxruntime", "openvino"}
    assert all(v > 0 for v in timing["ms_per_call"].values()) and timing["batch"] == 2 and timing["threads"] == 1
    assert "ms a call (2 frames of 64x64 px, 1 thread on " in capsys.readouterr().out
    assert "timing" not in compare_runtimes(run, tiny_dataset, ("onnxruntime",), max_frames=2, threads=1, time_batch=0)
