"""Simulation speed: physics step rate, camera render time, settle time for 10 objects.

Each figure is given with a baseline measured in the same run: the step rate of an empty world (table
and robot only), the render time without the depth-noise model, and real time for settling.

Usage: python benchmarks/sim_speed.py [--repeats 5]
"""

from __future__ import annotations

import argparse
import statistics
import time

import pybullet as p

from adqn.sim.arrangements import make_scene
from adqn.sim.scene import load_scene
from hardware.config import CellConfig
from hardware.pybullet.cell import build_sim_cell
from hardware.pybullet.world import PHYSICS_HZ

SETTLE_STEPS = 2 * PHYSICS_HZ  # 2 simulated seconds


def _steps_per_second(world, steps: int = 2400) -> float:  # type: ignore[no-untyped-def]
    t0 = time.perf_counter()
    world.step(steps)
    return steps / (time.perf_counter() - t0)


def main() -> None:
    """Print a markdown table."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    config = CellConfig()
    cell = build_sim_cell(config)
    cell.connect()
    try:
        empty_rate = _steps_per_second(cell.world)
        scene = make_scene("clutter", 10, seed=0, split="test")
        bodies = load_scene(cell.world.client, scene)
        t0 = time.perf_counter()
        cell.world.step(SETTLE_STEPS)
        settle = time.perf_counter() - t0
        loaded_rate = _steps_per_second(cell.world)
        camera = cell.cameras["overhead"]
        noisy = []
        clean = []
        for _ in range(args.repeats):
            t0 = time.perf_counter()
            camera.capture()
            noisy.append(time.perf_counter() - t0)
            t0 = time.perf_counter()
            camera.render_clean_depth()
            clean.append(time.perf_counter() - t0)
        for body in bodies:
            p.removeBody(body, physicsClientId=cell.world.client)
    finally:
        cell.close()
    sim_seconds = SETTLE_STEPS / PHYSICS_HZ
    print("| figure | value | baseline (same run) | ratio |")
    print("|---|---|---|---|")
    print(
        f"| physics steps/s, arm + 10 objects | {loaded_rate:.0f} | {empty_rate:.0f} (arm only) | "
        f"{loaded_rate / empty_rate:.2f} |"
    )
    noisy_s, clean_s = statistics.median(noisy), statistics.median(clean)
    print(
        f"| overhead D435 capture 640x480 with noise (s) | {noisy_s:.3f} | {clean_s:.3f} (noiseless render) "
        f"| {noisy_s / clean_s:.2f} |"
    )
    print(
        f"| settle 10 objects, {sim_seconds:.0f} simulated s (wall s) | {settle:.3f} | "
        f"{sim_seconds:.1f} (real time) | {sim_seconds / settle:.1f}x faster than real time |"
    )


if __name__ == "__main__":
    main()
