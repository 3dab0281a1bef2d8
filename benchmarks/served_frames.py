"""What the serving benchmarks share: the frames every request carries and the CPU flags they print.

Imported by the scripts beside it (``python benchmarks/<script>.py`` puts this folder on the path), so
the latency and the recording-cost figures are measured on the very same scene.
"""

from __future__ import annotations

from adqn.cpu import CpuInfo
from adqn.perception.grid import HeightmapSpec
from adqn.sim.env import SimEnv
from hardware.config import CellConfig
from hardware.types import RGBDFrame

FLAGS_SHOWN = ("avx2", "fma", "avx512f", "avx512_vnni", "avx512_bf16", "amx_bf16", "amx_int8")


def clutter_frames(spec: HeightmapSpec) -> list[RGBDFrame]:
    """Both fixed cameras' frames of a seeded 10-object clutter scene."""
    env = SimEnv(CellConfig(), spec)
    try:
        env.reset(kind="clutter", objects=10, seed=0)
        return env.capture()
    finally:
        env.close()


def shown_flags(cpu: CpuInfo) -> str:
    """The CPU's instruction-set flags that decide inference speed, or which of them it lacks."""
    return " ".join(flag for flag in FLAGS_SHOWN if flag in cpu.flags) or "none of " + ", ".join(FLAGS_SHOWN)
