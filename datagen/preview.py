"""A contact sheet of a dataset: frames with their masks overlaid and true centres marked.

For a sequence dataset, one strip per episode: every k-th frame, the true ball centre
marked and the phase written under it.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import cv2
import numpy as np

from armstrike import UserError, atomic_path, check_at_least, inside, read_json, read_png
from datagen.render import iter_jsonl, shard_tables
from datagen.sequence import FORMAT_NAME as SEQUENCE_FORMAT
from sim.viz import colorize_mask

__all__ = ["contact_sheet", "episode_strips"]

_PHASE_BGR = {"resting": (200, 200, 200), "rolling": (0, 255, 0), "airborne": (0, 255, 255),
              "in_bucket": (255, 128, 0), "off_table": (0, 0, 255), "hidden": (255, 0, 255)}


def _image(root: Path, meta: dict[str, Any], key: str, where: str, flags: int) -> np.ndarray:
    """The PNG a metadata line (``where``: its file and line) names under ``key``, read inside ``root``."""
    if key not in meta:
        raise UserError(f"{where}: no {key!r} field: render the dataset again")
    return read_png(inside(root, meta[key], where), flags, hint="render the dataset again (validate names every bad file)")


def _lines(root: Path, key: str = "meta") -> Any:
    """``(where, line)`` for every line of every shard's table ``key``, in order."""
    for table in shard_tables(root, key):
        for n, line in enumerate(iter_jsonl(table), 1):
            yield f"{table}:{n}", line


def _write(out: Path, sheet_rgb: np.ndarray) -> Path:
    out.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(out) as tmp:
        cv2.imwrite(str(tmp), sheet_rgb[..., ::-1])
    return out


def episode_strips(root: Path, out: Path, episodes: int = 8, every: int = 0, width: int = 12,
                   scale: int = 2) -> Path:
    """Write one strip per episode of sequence dataset ``root`` (the first ``episodes``) to ``out``.

    Each strip shows every ``every``-th frame (0: as many as fit ``width`` frames over the
    episode), with a cyan cross on the ball's true pixel centre, ``t`` and the frame's phase
    written below it (in the phase's colour); the strip's first cell names the episode,
    its strike kind and its outcome.
    """
    check_at_least("episodes", episodes)
    rows: list[np.ndarray] = []
    for ep_table, table in zip(shard_tables(root, "episodes_meta"), shard_tables(root), strict=True):
        eps = list(iter_jsonl(ep_table))
        frames = [(f"{table}:{n}", m) for n, m in enumerate(iter_jsonl(table), 1)]
        for ep in eps:
            if len(rows) == episodes:
                break
            mine = [(w, m) for w, m in frames if m.get("episode") == ep.get("episode")]
            if not mine:
                raise UserError(f"{table}: no frames of episode {ep.get('episode')}: render the dataset again")
            k = every if every > 0 else max(1, -(-len(mine) // width))
            cells = []
            for where, meta in mine[::k]:
                rgb = _image(root, meta, "rgb", where, cv2.IMREAD_COLOR)
                big = cv2.resize(rgb, None, fx=scale, fy=scale, interpolation=cv2.INTER_NEAREST)
                u, v = (np.asarray(meta["ball_uv_px"]) + 0.5) * scale
                cv2.drawMarker(big, (int(round(u)), int(round(v))), (255, 255, 0), cv2.MARKER_CROSS, 4 * scale, 1)
                label = np.zeros((14, big.shape[1], 3), np.uint8)
                cv2.putText(label, f"{meta['t']} {meta['phase']}", (2, 11), cv2.FONT_HERSHEY_PLAIN, 0.8,
                            _PHASE_BGR.get(meta["phase"], (255, 255, 255)), 1)
                cells.append(np.vstack([big, label]))
            cv2.putText(cells[0], f"e{ep['episode']} {ep['strike']['kind']} {ep['outcome']}", (2, 11),
                        cv2.FONT_HERSHEY_PLAIN, 0.8, (255, 255, 255), 1)
            rows.append(np.hstack(cells))
    if not rows:
        raise ValueError(f"{root} has no episodes")
    w = max(r.shape[1] for r in rows)
    sheet = np.vstack([np.pad(r, ((0, 2), (0, w - r.shape[1]), (0, 0))) for r in rows])
    return _write(out, sheet[..., ::-1])



def contact_sheet(root: Path, out: Path, count: int = 16, columns: int = 4, scale: int = 2,
                  alpha: float = 0.45) -> Path:
    """Write a grid of the first ``count`` frames of dataset ``root`` to ``out`` (PNG).

    Each cell shows the RGB frame with its class mask blended in, a cyan cross on
    the ball's true pixel centre and a yellow cross on the bucket rim's centre.
    A sequence dataset gets :func:`episode_strips` (``count`` episodes) instead.
    """
    check_at_least("--count", count)
    check_at_least("--columns", columns)
    doc = read_json(root / "dataset.json", missing_hint=f"is {root} a dataset folder?")
    if isinstance(doc, dict) and doc.get("format") == SEQUENCE_FORMAT:
        return episode_strips(root, out, episodes=count)
    cells = []
    for where, meta in _lines(root):
        if len(cells) == count:
            break
        rgb = _image(root, meta, "rgb", where, cv2.IMREAD_COLOR)[..., ::-1]
        mask = _image(root, meta, "mask", where, cv2.IMREAD_UNCHANGED)
        if mask.shape != rgb.shape[:2] or mask.ndim != 2:
            raise UserError(f"{where}: its mask is {mask.shape}, its frame {rgb.shape[:2]}: render the dataset again")
        blend = (rgb * (1 - alpha) + colorize_mask(mask) * alpha).astype(np.uint8)
        big = cv2.resize(blend, None, fx=scale, fy=scale, interpolation=cv2.INTER_NEAREST)
        for key, colour in (("ball_uv_px", (0, 255, 255)), ("bucket_uv_px", (255, 255, 0))):
            u, v = (np.asarray(meta[key]) + 0.5) * scale
            cv2.drawMarker(big, (int(round(u)), int(round(v))), colour, cv2.MARKER_CROSS, 4 * scale, 1)
        cv2.putText(big, str(meta["index"]), (3, 12), cv2.FONT_HERSHEY_PLAIN, 0.9, (255, 255, 255), 1)
        cells.append(big)
    if not cells:
        raise ValueError(f"{root} has no frames")
    h, w = cells[0].shape[:2]
    rows = -(-len(cells) // columns)
    sheet = np.zeros((rows * h, columns * w, 3), np.uint8)
    for i, cell in enumerate(cells):
        r, c = divmod(i, columns)
        sheet[r * h:(r + 1) * h, c * w:(c + 1) * w] = cell
    return _write(out, sheet)
