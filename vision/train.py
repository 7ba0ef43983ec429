"""The training loop: in-memory frames, augmentation, Dice + focal, AdamW, one-cycle/cosine.

Each epoch's shuffle and augmentation are seeded from ``(seed, epoch)``, and the
optimizer, scheduler and torch RNG are saved in ``last/`` after every epoch, with its weights, as
a unit (:mod:`vision.epoch`), so ``--resume RUN`` continues exactly as if the run had not stopped.
A new run goes into a new or empty ``--out``, or replaces an earlier run there with ``--overwrite``
(:func:`armstrike.check_new_run`, before anything is made or read). A full disk is one error
line naming the folder and its free space.
"""

from __future__ import annotations

import dataclasses
import json
import logging
import time
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import torch

from armstrike import (
    UserError,
    check_new_run,
    clear_run,
    commit,
    cpu_model,
    cut_events,
    disk_full_is_one_line,
    output_lock,
    progress,
    read_json,
    remove_temporaries,
    write_json,
)
from kinematics.camera import CameraConfig
from vision import sequences
from vision.augment import train_transform
from vision.checkpoint import (
    load_matching_state,
    load_model_state,
    load_train_state,
    read_detector_config,
    resolve_checkpoint,
)
from vision.config import DetectorTrainArgs
from vision.data import BASE_CLASS_NAMES, CLASS_NAMES, DatasetIndex, load_arrays, read_dataset
from vision.epoch import LAST_FILES, go_on, save_epoch, write_history
from vision.hashing import checkpoint_weights_sha256
from vision.losses import DiceFocalLoss
from vision.metrics import IoUAccumulator
from vision.model import (
    IMAGENET_MEAN,
    IMAGENET_STD,
    autocast,
    bf16_supported,
    build_model,
    pick_device,
    to_input,
)

__all__ = ["detector_config", "evaluate_iou", "train", "training_randomization"]

log = logging.getLogger(__name__)


def training_randomization(index: DatasetIndex) -> dict[str, Any] | None:
    """The look randomisation a dataset was rendered with, from its manifest.

    Returns:
        ``{"preset": NAME, "config": {...RandomizationConfig fields...}}`` as plain JSON
        (vision never imports sim; ``sim.randomization.randomization_from_dict`` reads
        the fields back), or None for a manifest that does not record it.
    """
    config = index.manifest.get("config", {})
    if not isinstance(config.get("randomization"), dict):
        return None
    return {"preset": config.get("preset"), "config": dict(config["randomization"])}


def detector_config(index: DatasetIndex, input_size: int, extras: list[DatasetIndex] | None = None
                    ) -> dict[str, Any]:
    """What a checkpoint needs to know of the scene: camera, ball radius, plane heights,
    and the training set's look randomisation (``"randomization"``, if its manifest has it).

    ``extras`` (``--extra-data``) are recorded under ``"extra_datasets"``; the scene is ``index``'s."""
    scene = index.manifest["config"]["scene"]
    res = index.resolution
    cam_fields = {f.name for f in dataclasses.fields(CameraConfig)}
    cam = CameraConfig(**{k: (tuple(v) if isinstance(v, list) else v)
                          for k, v in scene["camera"].items() if k in cam_fields} | {"width": res, "height": res})
    radius = float(scene["ball"]["radius"])
    bucket = scene["bucket"]
    randomization = training_randomization(index)
    return {
        "arch": "unet",
        "encoder": "resnet18",
        "classes": [{"id": i, "name": n} for i, n in enumerate(index.class_names)],
        "input_size": [input_size, input_size],
        "frame_size": [res, res],
        "normalisation": {"mean": list(IMAGENET_MEAN), "std": list(IMAGENET_STD), "scale": 1 / 255},
        "camera": {"K": cam.K.tolist(), "T_cam_world": cam.T_cam_world.tolist(), "width": res, "height": res},
        "ball_radius_m": radius,
        "ball_centre_z_world": float(scene["table"]["top_z"]) + radius,
        "bucket_rim_z_world": float(bucket["centre_xyz"][2]) + float(bucket["height"]) / 2.0,
        "bucket_outer_half_extent_m": float(bucket["inner_half_extent"]) + float(bucket["wall_thickness"]),
        "bucket_height_m": float(bucket["height"]),
        **({} if scene.get("obstacles") is None else
           {"obstacle_top_z_world": float(scene["table"]["top_z"]) + float(scene["obstacles"]["height_m"])}),
        "dataset": {"path": str(index.root), "manifest_sha256": index.manifest_sha256,
                    "frames": len(index), "seed": index.manifest.get("seed")},
        "extra_datasets": [{"path": str(e.root), "format": e.manifest.get("format"),
                            "manifest_sha256": e.manifest_sha256, "frames": len(e),
                            "seed": e.manifest.get("seed")} for e in extras or ()],
    } | ({} if randomization is None else {"randomization": randomization})


def _resize(rgbs: np.ndarray, masks: np.ndarray, size: int) -> tuple[np.ndarray, np.ndarray]:
    if rgbs.shape[1] == size:
        return rgbs, masks
    r = np.stack([cv2.resize(x, (size, size), interpolation=cv2.INTER_AREA) for x in rgbs])
    m = np.stack([cv2.resize(x, (size, size), interpolation=cv2.INTER_NEAREST) for x in masks])
    return r, m


def evaluate_iou(model: torch.nn.Module, rgbs: np.ndarray, masks: np.ndarray, device: torch.device,
                 bf16: bool, batch_size: int = 32, n_classes: int = len(BASE_CLASS_NAMES)) -> IoUAccumulator:
    """Per-class IoU of ``model`` (``n_classes`` outputs) over frames ``(N, H, W, 3)`` and masks ``(N, H, W)``."""
    acc = IoUAccumulator(n_classes)
    model.eval()
    with torch.inference_mode():
        for s in range(0, len(rgbs), batch_size):
            x = to_input(torch.from_numpy(rgbs[s:s + batch_size]).to(device))
            with autocast(device, bf16):
                pred = model(x.contiguous(memory_format=torch.channels_last)).argmax(1)
            acc.update(pred, torch.from_numpy(masks[s:s + batch_size]))
    return acc


def _crop_origin(mask: np.ndarray, crop: int, rng: np.random.Generator) -> tuple[int, int]:
    """Top-left corner of a training crop: around the ball 40 % of the time, around the bucket
    20 % (where each is in view: the windows read both), else anywhere."""
    h, w = mask.shape
    pick = rng.random()
    target = "ball" if pick < 0.4 else "bucket" if pick < 0.6 else None
    vs, us = np.nonzero(mask == CLASS_NAMES.index(target)) if target else ((), ())
    if len(vs):
        v0 = int(vs.mean()) - int(rng.integers(crop // 8, crop - crop // 8))
        u0 = int(us.mean()) - int(rng.integers(crop // 8, crop - crop // 8))
    else:
        v0, u0 = int(rng.integers(0, h - crop + 1)), int(rng.integers(0, w - crop + 1))
    return int(np.clip(v0, 0, h - crop)), int(np.clip(u0, 0, w - crop))


def _augment_batch(transform, rgbs: np.ndarray, masks: np.ndarray, crop: int | None,
                   rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Augment each frame; with ``crop``, cut a ``crop`` x ``crop`` window first (masks stay exact)."""
    size = crop or rgbs.shape[1]
    out_r = np.empty((len(rgbs), size, size, 3), np.uint8)
    out_m = np.empty((len(rgbs), size, size), np.uint8)
    for i in range(len(rgbs)):
        rgb, mask = rgbs[i], masks[i]
        if crop:
            v0, u0 = _crop_origin(mask, crop, rng)
            rgb, mask = rgb[v0:v0 + crop, u0:u0 + crop], mask[v0:v0 + crop, u0:u0 + crop]
        r = transform(image=np.ascontiguousarray(rgb), mask=np.ascontiguousarray(mask))
        out_r[i], out_m[i] = r["image"], r["mask"]
    return out_r, out_m


def read_training_set(path: Path, seq_stride: int = 1) -> DatasetIndex:
    """A frame dataset, or every ``seq_stride``-th frame of a sequence dataset's episodes."""
    doc = read_json(Path(path) / "dataset.json", missing_hint=f"is {path} a dataset folder? (render one "
                    "with python -m datagen render or render-seq)", invalid_hint="render it again")
    if isinstance(doc, dict) and doc.get("format") == sequences.FORMAT_NAME:
        return sequences.sequence_frames(sequences.read_sequences(path), seq_stride)
    return read_dataset(path)


def _load(args: DetectorTrainArgs) -> tuple[DatasetIndex, tuple[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray],
                                    list[DatasetIndex]]:
    index = read_dataset(args.data)
    rgbs, masks = load_arrays(index, progress=True)
    if args.max_frames is not None:
        rgbs, masks = rgbs[: args.max_frames], masks[: args.max_frames]
    extras = [read_training_set(p, args.seq_stride) for p in args.extra_data]
    for p, extra in zip(args.extra_data, extras, strict=True):
        if extra.resolution != index.resolution:
            raise UserError(f"--extra-data {p} is {extra.resolution} px, --data is {index.resolution} px")
        _check_classes("--extra-data", p, extra, index)
    if args.val is not None:
        val_index = read_training_set(args.val, args.seq_stride)
        if val_index.resolution != index.resolution:
            raise UserError(f"--val {args.val} is {val_index.resolution} px, --data is {index.resolution} px")
        _check_classes("--val", args.val, val_index, index)
        val = load_arrays(val_index, progress=True)
    else:
        n_val = max(1, int(round(len(rgbs) * args.val_fraction)))
        if n_val >= len(rgbs):
            raise UserError(f"--data {args.data} has too few frames to hold out {n_val} for validation")
        val = rgbs[-n_val:], masks[-n_val:]
        rgbs, masks = rgbs[:-n_val], masks[:-n_val]
    if extras:
        more = [load_arrays(e, progress=True) for e in extras]
        rgbs = np.concatenate([rgbs] + [r for r, _ in more])
        masks = np.concatenate([masks] + [m for _, m in more])
    size = args.image_size or index.resolution
    return index, _resize(rgbs, masks, size), _resize(*val, size), extras


def _check_classes(option: str, path: Path, other: DatasetIndex, index: DatasetIndex) -> None:
    """A dataset beside ``--data`` may list fewer classes than it (frames without posts), not more."""
    if len(other.class_names) > len(index.class_names):
        raise UserError(f"{option} {path} has the classes {other.class_names}, --data {index.root} only "
                        f"{index.class_names}: train on a --data with every class (render it with --level obstacles)")


def _resume_args(run: Path) -> DetectorTrainArgs:
    path = run / "config.json"
    doc = read_json(path, "--resume needs a run folder made by python -m vision train")
    paths = {"data", "val", "out", "init"}
    fields = {f.name for f in dataclasses.fields(DetectorTrainArgs)}
    kwargs = {k: (Path(v) if k in paths and v is not None else v) for k, v in doc.items() if k in fields}
    try:
        kwargs["extra_data"] = tuple(Path(p) for p in kwargs.get("extra_data", ()))
        return DetectorTrainArgs(**(kwargs | {"resume": None, "overwrite": False, "out": run, "stop_after": None}))
    except UserError as exc:
        raise UserError(f"{path}: {exc}: it is not the config vision train wrote") from exc
    except (TypeError, ValueError) as exc:
        raise UserError(f"{path}: not the config vision train wrote ({exc})") from exc


def _is_run(folder: Path) -> bool:
    """Whether ``folder`` holds a run of ``vision train`` (the ``config.json`` it writes)."""
    try:
        doc = json.loads((folder / "config.json").read_text())
    except (OSError, UnicodeDecodeError, ValueError):
        return False
    return isinstance(doc, dict) and {"data", "out", "epochs"} <= set(doc)


def _check_out(args: DetectorTrainArgs) -> bool:
    """Whether a new run may go into ``--out`` (else one error line) and an earlier run there is
    to be deleted first (``--overwrite``); none of the datasets or weights the run reads may lie
    inside it then."""
    inputs = [("--data", args.data), ("--val", args.val), ("--init-from", args.init),
              *(("--extra-data", p) for p in args.extra_data)]
    return check_new_run(args.out, "vision train", _is_run, overwrite=args.overwrite, inputs=inputs)


def _check_crop(args: DetectorTrainArgs) -> None:
    """A ``--crop`` that fits the frames (the network's input: ``--data``'s resolution unless
    ``--image-size`` says otherwise, which DetectorTrainArgs checks itself)."""
    if args.crop is None or args.image_size is not None or args.data is None:
        return
    resolution = read_dataset(args.data).resolution
    if args.crop > resolution:
        raise UserError(f"--crop {args.crop} is larger than the {resolution} px frames of --data {args.data}: "
                        f"use --crop {max(32, resolution // 32 * 32)} at most, or a larger --image-size")


def train(args: DetectorTrainArgs) -> dict[str, Any]:
    """Run (or resume) a training run; returns the final history entry."""
    resume, code = args.resume, commit()  # the code this process runs, read before a commit made meanwhile
    if resume is None:  # before anything is made or read
        _check_out(args)
        _check_crop(args)
    else:
        args = dataclasses.replace(_resume_args(Path(resume)), stop_after=args.stop_after)
    if args.threads:
        torch.set_num_threads(args.threads)
    device = pick_device(args.device)
    use_bf16 = args.bf16 and bf16_supported(device)
    out = Path(args.out)
    init = None
    if args.init is not None and resume is None:  # read before the run folder is made
        init = resolve_checkpoint(args.init)
        init_config = read_detector_config(init)
    if init is not None:  # its weights checked before the folder is made (and again as they load)
        checkpoint_weights_sha256(init)
    elif resume is not None and (out / "last" / LAST_FILES[-1]).is_file():  # a whole last/'s, before the data is read
        checkpoint_weights_sha256(out / "last")
    # one run writes a run folder at a time (refused before reading data); a full disk is one line
    with output_lock(out), disk_full_is_one_line(out, lambda: go_on(out)):
        if resume is None and _check_out(args):  # checked again, now that the folder is this process's
            clear_run(out)
        remove_temporaries(out)  # a killed run's, which no one else removes
        index, (rgbs, masks), (val_rgbs, val_masks), extras = _load(args)
        size = rgbs.shape[1]
        if resume is None:  # the options, and the CPU and code they ran on (a resume keeps the start's)
            write_json(out / "config.json", _jsonable(args) | {"cpu": cpu_model(), "commit": code}, indent=1)

        torch.manual_seed(args.seed)
        names = index.class_names
        model = build_model(encoder=args.encoder, classes=len(names), encoder_depth=args.encoder_depth,
                            decoder_channels=args.decoder_channels).to(device).to(
            memory_format=torch.channels_last)
        criterion = DiceFocalLoss(args.dice_weight, args.focal_weight)
        optimizer = torch.optim.AdamW(model.parameters(), lr=args.lr, weight_decay=args.weight_decay)
        steps_per_epoch = max(1, len(rgbs) // args.batch_size)
        total = steps_per_epoch * args.epochs
        if args.schedule == "onecycle":
            scheduler = torch.optim.lr_scheduler.OneCycleLR(optimizer, max_lr=args.lr, total_steps=total,
                                                            pct_start=0.15)
        else:
            scheduler = torch.optim.lr_scheduler.CosineAnnealingLR(optimizer, T_max=total)
        start_epoch, best, history = 0, -1.0, []
        if init is not None:
            depth = int(init_config.get("encoder_depth", 5))
            init_classes = len(init_config.get("classes", ()))
            same_encoder = init_config.get("encoder", "resnet18") == args.encoder
            same_decoder = init_config.get("decoder_channels") == (list(args.decoder_channels)
                                                                    if args.decoder_channels else None)
            if depth == args.encoder_depth and init_classes == len(names) and same_encoder and same_decoder:
                load_model_state(init, model)
                log.info("initialised from %s", args.init)
            else:  # a shallower network, or one with fewer classes: what it shares, the rest afresh
                loaded, total = load_matching_state(init, model)
                log.info("initialised %d of %d tensors from %s (encoder depth %d -> %d, %d -> %d classes)", loaded,
                         total, args.init, depth, args.encoder_depth, init_classes, len(names))
        if resume is not None:
            load_model_state(out / "last", model)
            state = load_train_state(out / "last", optimizer, scheduler)
            start_epoch, best, history = state["epoch"], state["best_miou"], state["history"]
            write_history(out, history)  # cut back to last/: a run killed after it logged more
            log.info("resuming %s after epoch %d", out, start_epoch)
        writer = None
        if args.tensorboard:
            from torch.utils.tensorboard import SummaryWriter

            if resume is not None:  # what a killed run logged after last/: losses by batch, eval/ by epoch
                cut_events(out / "tb", start_epoch * steps_per_epoch - 1, {"eval/": start_epoch})
            writer = SummaryWriter(str(out / "tb"))
        base_config = detector_config(index, size, extras) | {"training": _jsonable(args), "encoder": args.encoder,
                                                              "encoder_depth": args.encoder_depth,
                                                              **({"decoder_channels": list(args.decoder_channels)}
                                                                 if args.decoder_channels else {})}
        stop = args.epochs if args.stop_after is None else min(args.epochs, args.stop_after)
        for epoch in range(start_epoch, stop):
            t0 = time.perf_counter()
            rng = np.random.default_rng(np.random.SeedSequence([args.seed, epoch]))
            transform = train_transform(int(rng.integers(2**31)), args.augment)
            order = rng.permutation(len(rgbs))
            model.train()
            losses = []
            bar = progress(range(steps_per_epoch), desc=f"epoch {epoch + 1}/{args.epochs}", leave=False)
            for step in bar:
                idx = np.sort(order[step * args.batch_size:(step + 1) * args.batch_size])
                xb, yb = _augment_batch(transform, rgbs[idx], masks[idx], args.crop, rng)
                x = to_input(torch.from_numpy(xb).to(device)).contiguous(memory_format=torch.channels_last)
                y = torch.from_numpy(yb).long().to(device)
                with autocast(device, use_bf16):
                    logits = model(x)
                loss = criterion(logits, y)
                optimizer.zero_grad(set_to_none=True)
                loss.backward()
                optimizer.step()
                scheduler.step()
                losses.append(float(loss.detach()))
                bar.set_postfix(loss=f"{np.mean(losses[-20:]):.4f}")
                if writer is not None:
                    gstep = epoch * steps_per_epoch + step
                    writer.add_scalar("losses/train", losses[-1], gstep)
                    writer.add_scalar("charts/lr", scheduler.get_last_lr()[0], gstep)
            acc = evaluate_iou(model, val_rgbs, val_masks, device, use_bf16, n_classes=len(names))
            iou = acc.per_class_iou()
            entry = {"epoch": epoch + 1, "train_loss": float(np.mean(losses)), "val_miou": float(iou.mean()),
                     "val_iou": dict(zip(names, map(float, iou), strict=True)),
                     "seconds": time.perf_counter() - t0, "frames": int(steps_per_epoch * args.batch_size)}
            history.append(entry)
            if writer is not None:
                writer.add_scalar("eval/miou", entry["val_miou"], epoch + 1)
                for name, v in entry["val_iou"].items():
                    writer.add_scalar(f"eval/iou_{name}", v, epoch + 1)
                writer.flush()
            config = base_config | {"epoch": epoch + 1, "val": entry}
            better, best = entry["val_miou"] > best, max(best, entry["val_miou"])
            save_epoch(out, model, config, optimizer, scheduler, {"epoch": epoch + 1, "best_miou": best,
                                                                  "history": history},
                       best=better, keep=args.keep_epochs)
            write_history(out, history)
            print(f"epoch {epoch + 1}/{args.epochs}: loss {entry['train_loss']:.4f}, val mIoU "
                  f"{entry['val_miou']:.4f}, ball IoU {entry['val_iou']['ball']:.4f} ({entry['seconds']:.0f} s)",
                  flush=True)
        if writer is not None:
            writer.close()
        return history[-1] if history else {}


def _jsonable(args: DetectorTrainArgs) -> dict[str, Any]:
    def plain(v: Any) -> Any:
        return str(v) if isinstance(v, Path) else [plain(x) for x in v] if isinstance(v, tuple) else v

    return {k: plain(v) for k, v in dataclasses.asdict(args).items()}
