"""The segmentation network: ``smp.Unet("resnet18")`` with 5 classes, no downloaded weights."""

from __future__ import annotations

import os

import torch

from armstrike import UserError
from vision.config import ENCODERS

__all__ = ["ENCODERS", "IMAGENET_MEAN", "IMAGENET_STD", "autocast", "bf16_supported", "build_model", "cpu_capability",
           "pick_device", "precision_report", "to_input"]

os.environ.setdefault("HF_HUB_OFFLINE", "1")

IMAGENET_MEAN = (0.485, 0.456, 0.406)
"""Per-channel mean of RGB in [0, 1], subtracted before the network."""
IMAGENET_STD = (0.229, 0.224, 0.225)
"""Per-channel standard deviation, divided by before the network."""


DECODER_CHANNELS = (256, 128, 64, 32, 16)
"""smp's UNet decoder widths at encoder depth 5; a shallower network keeps the last ones."""


def build_model(arch: str = "unet", encoder: str = "resnet18", classes: int = 5,
                encoder_depth: int = 5, decoder_channels: tuple[int, ...] | None = None) -> torch.nn.Module:
    """A randomly initialised segmentation network (``encoder_weights=None``: never downloads).

    ``encoder_depth`` 5 is the paper's ResNet18-UNet; 4 or 3 stops the encoder a stage or two
    early (stride 16 or 8, the decoder's last widths): a lighter network for small windows, as
    is ``encoder="mobilenet_v2"`` (:data:`ENCODERS`). ``decoder_channels`` (one width per
    encoder stage used) narrows the decoder, most of a full frame's cost; None: smp's widths.
    """
    import segmentation_models_pytorch as smp

    if arch != "unet":
        raise ValueError(f"unknown arch {arch!r}: only 'unet' is supported")
    if encoder not in ENCODERS:
        raise ValueError(f"unknown encoder {encoder!r}: use one of {', '.join(ENCODERS)}")
    if encoder_depth not in (3, 4, 5):
        raise ValueError(f"encoder_depth {encoder_depth}: use 3, 4 or 5")
    widths = DECODER_CHANNELS[5 - encoder_depth:] if decoder_channels is None else tuple(decoder_channels)
    if len(widths) != encoder_depth or min(widths) < 1:
        raise ValueError(f"decoder_channels {widths}: give {encoder_depth} positive widths, one per encoder stage")
    return smp.Unet(encoder, encoder_weights=None, classes=classes, encoder_depth=encoder_depth,
                    decoder_channels=widths)


def pick_device(device: str = "auto") -> torch.device:
    """``"auto"``: CUDA when present, else CPU; otherwise the named device (``cpu``, ``cuda``,
    ``cuda:N``); a device string torch does not know, or a CUDA GPU that is not here, is one
    :class:`~armstrike.UserError` line (``--device``)."""
    if device == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    try:
        dev = torch.device(device)
    except (RuntimeError, TypeError):
        raise UserError(f"--device {device!r}: use auto, cpu, cuda or cuda:N") from None
    if dev.type == "cuda":
        count = torch.cuda.device_count() if torch.cuda.is_available() else 0
        if count == 0:
            raise UserError(f"--device {device}: no CUDA GPU here (torch sees none): use --device cpu or auto")
        if dev.index is not None and dev.index >= count:
            raise UserError(f"--device {device}: this machine has {count} CUDA GPU(s), cuda:0 to cuda:{count - 1}")
    return dev


def bf16_supported(device: torch.device) -> bool:
    """Whether bf16 autocast is worth it on ``device`` (CUDA with bf16, or a CPU with AVX512-BF16/AMX)."""
    if device.type == "cuda":
        return torch.cuda.is_bf16_supported()
    if not cpu_capability().startswith("AVX512"):  # e.g. ATEN_CPU_CAPABILITY=avx2
        return False
    isa = os.environ.get("ONEDNN_MAX_CPU_ISA", "").upper()
    if isa and not (isa.startswith("AVX512_CORE_BF16") or isa.startswith("AVX512_CORE_AMX")
                    or isa in ("ALL", "AVX10_1_512", "AVX10_1_512_AMX", "AVX10_1_512_AMX_FP16")):
        return False  # oneDNN capped below the bf16 kernels: bf16 would be emulated
    cpu = getattr(torch, "cpu", None)
    probes = ("_is_amx_tile_supported", "_is_avx512_bf16_supported")
    return any(bool(getattr(cpu, p, lambda: False)()) for p in probes)


def cpu_capability() -> str:
    """The vector kernels ATen dispatches to on this CPU (``"AVX2"``, ``"AVX512"``, ...);
    ``ATEN_CPU_CAPABILITY`` lowers it."""
    get = getattr(torch.backends.cpu, "get_cpu_capability", None)
    return str(get()) if get is not None else "unknown"


def precision_report(device: torch.device) -> dict[str, object]:
    """What a run on ``device`` computes with: the ATen kernels, oneDNN's ISA cap, whether
    bf16 is native (the probe :func:`bf16_supported` applies) and the threads."""
    return {"device": str(device), "aten_cpu_capability": cpu_capability(),
            "onednn_max_cpu_isa": os.environ.get("ONEDNN_MAX_CPU_ISA") or "default",
            "bf16_native": bf16_supported(device), "threads": torch.get_num_threads()}


def autocast(device: torch.device, enabled: bool):
    """bf16 autocast context on ``device`` (a no-op context when disabled)."""
    return torch.autocast(device_type=device.type, dtype=torch.bfloat16, enabled=enabled)


def to_input(
    rgb_uint8: torch.Tensor,
    mean: tuple[float, float, float] = IMAGENET_MEAN,
    std: tuple[float, float, float] = IMAGENET_STD,
) -> torch.Tensor:
    """``(N, H, W, 3)`` uint8 -> normalised ``(N, 3, H, W)`` float32."""
    x = rgb_uint8.permute(0, 3, 1, 2).float().div_(255.0)
    m = torch.tensor(mean, device=x.device).view(1, 3, 1, 1)
    s = torch.tensor(std, device=x.device).view(1, 3, 1, 1)
    return (x - m) / s
