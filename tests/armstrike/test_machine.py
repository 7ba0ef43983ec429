"""armstrike.machine: a CPU is named by its model and its widest vector extension."""

from __future__ import annotations

from pathlib import Path

import pytest

from armstrike import machine
from armstrike.machine import cpu_isa, cpu_model


def test_the_widest_vector_extension_names_the_machine() -> None:
    assert cpu_isa({"sse2", "avx2", "fma"}) == "AVX2 only"
    assert cpu_isa({"avx2", "avx512f", "avx512bw"}) == "AVX-512"
    assert cpu_isa({"avx2", "avx512f", "avx512_bf16"}) == "AVX-512 BF16"
    assert cpu_isa({"avx2", "avx512f", "avx512_bf16", "amx_tile", "amx_bf16"}) == "AMX"
    assert cpu_isa({"sse2"}) is None


def test_two_cpus_of_one_model_name_are_told_apart(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    def named(flags: str) -> str:
        info = tmp_path / "cpuinfo"
        info.write_text(f"processor\t: 0\nmodel name\t: AMD EPYC\nflags\t\t: {flags}\n\nprocessor\t: 1\n"
                        f"model name\t: AMD EPYC\nflags\t\t: {flags}\n")
        real = Path

        monkeypatch.setattr(machine, "Path", lambda p: info if p == "/proc/cpuinfo" else real(p))
        return cpu_model()

    assert named("fpu sse2 avx2 fma") == "AMD EPYC (AVX2 only)"
    assert named("fpu sse2 avx2 avx512f avx512_bf16") == "AMD EPYC (AVX-512 BF16)"
    assert named("fpu sse2") == "AMD EPYC"
