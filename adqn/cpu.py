"""What this machine's CPU can do, for choices that depend on it (training precision, memory format).

Linux lists the CPU's model name and instruction-set flags in ``/proc/cpuinfo``. Elsewhere (or when the
file cannot be read) the model comes from :mod:`platform` and the flag set is empty, which reads as "no
native bf16": the safe answer, since fp32 is correct everywhere and only slower where bf16 is native.
Every decision takes the flags as a parameter, so tests can hand it any CPU's flags.
"""

from __future__ import annotations

import platform
from collections.abc import Collection
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

CPUINFO = Path("/proc/cpuinfo")
# Instructions that compute bf16 matrix products in hardware. Without them torch's bf16 autocast on CPU
# converts to and from fp32 around every kernel, and an AVX2-only AMD EPYC trains the cpu preset several
# times slower in bf16 than in fp32 (BENCHMARKS.md, training speed).
BF16_FLAGS = ("amx_bf16", "avx512_bf16")

Precision = Literal["fp32", "bf16"]


@dataclass(frozen=True)
class CpuInfo:
    """The CPU's model name and its instruction-set flags (lower case, as Linux spells them)."""

    model: str
    flags: frozenset[str]


@dataclass(frozen=True)
class PrecisionChoice:
    """A resolved compute precision and why it was chosen (for the log and the run's record)."""

    precision: Precision
    reason: str


def parse_cpuinfo(text: str) -> CpuInfo:
    """The model name and flags of the first processor listed in ``/proc/cpuinfo`` text.

    x86 kernels name them ``model name`` and ``flags``; arm64 kernels list ``Features`` and often no model
    name, in which case the model is left to :func:`platform.processor`.
    """
    model, flags = "", ""
    for line in text.splitlines():
        key, sep, value = line.partition(":")
        if not sep:
            continue
        key = key.strip().lower()
        if key == "model name" and not model:
            model = value.strip()
        elif key in ("flags", "features") and not flags:
            flags = value
    return CpuInfo(model=model or _platform_model(), flags=frozenset(flags.lower().split()))


def read_cpu_info(path: Path = CPUINFO) -> CpuInfo:
    """This machine's CPU; an empty flag set where ``path`` is absent or unreadable (not Linux)."""
    try:
        text = path.read_text(errors="replace")
    except OSError:
        return CpuInfo(model=_platform_model(), flags=frozenset())
    return parse_cpuinfo(text)


def native_bf16(flags: Collection[str]) -> bool:
    """Whether the CPU multiplies bf16 matrices in hardware (AMX or AVX-512 BF16)."""
    return any(flag in flags for flag in BF16_FLAGS)


def auto_precision(cpu: CpuInfo) -> PrecisionChoice:
    """bf16 where the CPU computes it natively, fp32 otherwise, with the reason in words."""
    if native_bf16(cpu.flags):
        found = "/".join(flag for flag in BF16_FLAGS if flag in cpu.flags)
        return PrecisionChoice("bf16", f"{cpu.model}: {found} computes bf16 natively")
    return PrecisionChoice(
        "fp32",
        f"{cpu.model}: no amx_bf16/avx512_bf16; bf16 autocast would be emulated and slow",
    )


def _platform_model() -> str:
    return platform.processor() or platform.machine() or "unknown CPU"
