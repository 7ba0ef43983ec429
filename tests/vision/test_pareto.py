"""``python -m vision pareto``: error against cost per runtime, the front, and the page it writes into."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from vision.pareto import DOC_BEGIN, DOC_END, front


def _row(inp: str, ms: float, p95: float) -> dict:
    return {"input": inp, "ms": ms, "ball_p95_mm": p95}


def test_the_front_keeps_the_rows_no_cheaper_and_better_row_beats_within_their_input() -> None:
    rows = [_row("128 px frames", 1.0, 2.0), _row("128 px frames", 2.0, 1.0), _row("128 px frames", 2.5, 1.5),
            _row("128 px frames", 1.0, 2.0), _row("64 px windows", 9.0, 9.0), _row("128 px frames", 0.5, float("nan"))]
    # the third is beaten by the second; equal rows both stay; another input has its own front; NaN never
    assert front(rows) == [True, True, False, True, True, False]
    # errors alike to 0.01 mm (two runtimes of one network): the cheaper one alone is on the front
    assert front([_row("128 px frames", 40.0, 4.2671), _row("128 px frames", 42.0, 4.2670)]) == [True, False]


@pytest.mark.slow
def test_pareto_measures_each_runtime_and_writes_between_the_pages_markers(tiny_run: Path, tiny_dataset: Path,
                                                                          tmp_path: Path, capsys) -> None:
    from vision.cli import main
    from vision.hashing import checkpoint_weights_sha256
    from vision.runtime import candidates

    page = tmp_path / "results.md"
    page.write_text(f"# Results\n\nbefore\n{DOC_BEGIN}\nold table\n{DOC_END}\nafter\n")
    out = tmp_path / "pareto"
    assert main(["pareto", "--detectors", str(tiny_run), "--data", str(tiny_dataset), "--out", str(out),
                 "--doc", str(page), "--max-frames", "4", "--budget-s", "0.01", "--batch", "2"]) == 0
    doc = json.loads((out / "pareto.json").read_text())
    names, _ = candidates(tiny_run / "best", checkpoint_weights_sha256(tiny_run / "best"))
    assert [r["runtime"].split(" ")[0] for r in doc["rows"]] == names  # every runtime that can run it here
    assert all(r["input"] == "64 px frames" and r["ms"] > 0 for r in doc["rows"])
    assert doc["provenance"]["cpu_model"] and "pareto" in doc["provenance"]["command"]
    text = page.read_text()
    assert text.startswith("# Results\n\nbefore\n" + DOC_BEGIN + "\n| input |") and text.endswith(DOC_END + "\nafter\n")
    assert "old table" not in text and (out / "pareto.md").read_text() in text


def test_pareto_refuses_a_page_without_markers_and_a_checkpoint_without_its_dataset(tiny_run: Path, tiny_dataset: Path,
                                                                                   tmp_path: Path, capsys) -> None:
    from vision.cli import main

    page = tmp_path / "page.md"
    page.write_text("# no markers\n")
    base = ["pareto", "--detectors", str(tiny_run), "--out", str(tmp_path / "p")]
    assert main([*base, "--data", str(tiny_dataset), "--doc", str(page)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "no pareto markers" in err[0] and not (tmp_path / "p").exists()
    assert page.read_text() == "# no markers\n"
    from tests.vision.conftest import render

    other = render(tmp_path / "d32", frames=2, resolution=32)
    assert main([*base, "--data", str(other)]) == 2
    assert "no --data of its 64 px frames" in capsys.readouterr().err
