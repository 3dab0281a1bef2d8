"""Training speed: a 16-rotation forward pass and one TD update, per preset, in three ways of computing.

- fp32 eager: the same network in fp32, contiguous memory, torch's default thread settings (the baseline);
- bf16: bf16 autocast with channels_last memory (the cpu preset's setting before "auto");
- auto: the preset as configured, its "auto" precision resolved for this CPU (bf16 where the CPU has
  amx_bf16 or avx512_bf16, fp32 otherwise; adqn.rl.learner.resolve_compute).

All run in this process on the same inputs, so the ratios are what to read; absolute times vary with the
machine. The CPU's model and the flags that decided "auto" are printed first. Actions per hour are
estimated from the measured forward + update time of "auto" plus a measured simulated step.

Usage: python benchmarks/train_speed.py [--presets cpu paper] [--repeats 3] [--no-bf16]
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time

import numpy as np
import torch

from adqn.cpu import BF16_FLAGS, read_cpu_info
from adqn.perception.grid import HeightmapSpec
from adqn.perception.heightmap import Heightmaps
from adqn.rl.config import make_train_config
from adqn.rl.learner import QLearner, resolve_compute
from adqn.rl.replay import Batch, ReplayBuffer, StoredObservation


def _state(spec: HeightmapSpec, rng: np.random.Generator) -> Heightmaps:
    h, w = spec.shape
    depth = np.zeros((h, w), np.float32)
    for _ in range(8):
        r, c = rng.integers(10, h - 30, size=2)
        depth[r : r + 20, c : c + 20] = rng.uniform(0.02, 0.08)
    color = rng.integers(0, 255, size=(h, w, 3), dtype=np.uint8)
    return Heightmaps(color=color, valid=np.ones((h, w), bool), depth=depth, spec=spec)


def _batch(states: list[Heightmaps], rng: np.random.Generator) -> tuple[Batch, list[Heightmaps]]:
    """A mini-batch of ``states`` with random transitions, through a replay as training samples one (its
    depth stored in float16), and the states as the batch holds them."""
    spec = states[0].spec
    h, w = spec.shape
    with tempfile.TemporaryDirectory() as root:
        replay = ReplayBuffer(root, capacity=len(states))
        for step, state in enumerate(states):
            slot = replay.add(
                obs_id=replay.add_observation(StoredObservation.of(state)),
                primitive=int(rng.integers(0, 2)),
                rotation=int(rng.integers(0, 16)),
                row=int(rng.integers(0, h)),
                col=int(rng.integers(0, w)),
                reward=float(rng.uniform(0, 1)),
                step=step,
            )
            replay.complete(slot, next_obs_id=-1, next_max_q=float(rng.uniform(0, 1)))
        batch = replay.batch(np.arange(len(states)))
    return batch, batch.states(spec)


def _time(fn, repeats: int) -> float:  # type: ignore[no-untyped-def]
    fn()  # warm-up (allocations, kernels)
    samples = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        samples.append(time.perf_counter() - t0)
    return statistics.median(samples)


VARIANTS: dict[str, dict[str, object]] = {
    "fp32": {"precision": "fp32", "channels_last": False},
    "bf16": {"precision": "bf16", "channels_last": True},
    "auto": {},
}


def measure(
    preset: str, repeats: int, batch_size: int | None = None, *, variants: tuple[str, ...] = tuple(VARIANTS)
) -> dict[str, dict[str, float]]:
    """Seconds per forward and per update of each variant (see the module docstring) of a preset.

    ``batch_size`` overrides the preset's mini-batch (the paper's 64 does not fit a CPU's memory with
    ResNet-50 trunks at 320 x 320; the update time then scales about linearly with the batch).
    """
    rng = np.random.default_rng(0)
    extra = {} if batch_size is None else {"batch_size": batch_size}
    out: dict[str, dict[str, float]] = {}
    for label in variants:
        config = make_train_config(preset, "adqn", **VARIANTS[label], **extra)
        learner = QLearner(config.network, config)
        state = _state(config.heightmap, rng)
        batch, states = _batch([_state(config.heightmap, rng) for _ in range(config.batch_size)], rng)
        out[label] = {
            "forward": _time(lambda: learner.q_maps(state), repeats),  # noqa: B023
            "update": _time(lambda: learner.update(batch, states), repeats),  # noqa: B023
            "batch_size": float(config.batch_size),
        }
    return out


def main() -> None:
    """Print the CPU, the automatic choice, and a markdown table of the measurements and ratios."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--presets", nargs="+", default=["cpu", "paper"])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument(
        "--paper-batch", type=int, default=4, help="mini-batch for the paper preset's update (64 needs a GPU)"
    )
    parser.add_argument(
        "--sim-step", type=float, default=None, help="seconds per simulated action (measured if absent)"
    )
    parser.add_argument(
        "--no-bf16", action="store_true", help="skip the bf16 column (minutes per update without AMX)"
    )
    args = parser.parse_args()
    variants = tuple(v for v in VARIANTS if not (args.no_bf16 and v == "bf16"))
    cpu = read_cpu_info()
    found = sorted(set(BF16_FLAGS) & cpu.flags)
    sim_step = args.sim_step if args.sim_step is not None else _sim_step()
    print(f"CPU {cpu.model}; bf16 flags: {', '.join(found) if found else 'none of ' + '/'.join(BF16_FLAGS)}")
    print(
        f"torch {torch.__version__}, {torch.get_num_threads()} threads; "
        f"simulated action {sim_step:.2f} s wall"
    )
    print()
    heads = ["preset", "batch", "auto is"]
    for step in ("forward", "update"):
        heads += [f"{step} {v} (s)" for v in variants] + [f"{step} auto / fp32"]
    heads.append("actions/h (auto)")
    print("| " + " | ".join(heads) + " |")
    print("|" + "---|" * len(heads))
    for preset in args.presets:
        m = measure(preset, args.repeats, args.paper_batch if preset == "paper" else None, variants=variants)
        compute = resolve_compute(make_train_config(preset, "adqn"), cpu)
        row = [preset, str(int(m["auto"]["batch_size"]))]
        row.append(f"{compute.precision}{', channels_last' if compute.channels_last else ''}")
        for step in ("forward", "update"):
            row += [f"{m[v][step]:.2f}" for v in variants]
            row.append(f"{m['auto'][step] / m['fp32'][step]:.2f}")
        per_action = m["auto"]["forward"] + m["auto"]["update"] + sim_step
        row.append(f"{3600 / per_action:.0f}")
        print("| " + " | ".join(row) + " |")


def _sim_step() -> float:
    """Wall time of one simulated grasp with observation (2 cameras), from a short run of the heuristic."""
    from adqn.agents import HeuristicAgent, Observation
    from adqn.perception.heightmap import make_heightmaps
    from adqn.sim.env import SimEnv
    from hardware.config import CellConfig

    env = SimEnv(CellConfig(), HeightmapSpec())
    try:
        env.reset(kind="clutter", objects=6, seed=0)
        agent = HeuristicAgent()
        times = []
        for _ in range(3):
            t0 = time.perf_counter()
            frames = env.capture()
            decision = agent.act(Observation(frames, make_heightmaps(frames, env.spec)))
            if not decision.actions:
                break
            env.step(decision.actions[0])
            times.append(time.perf_counter() - t0)
        return statistics.median(times) if times else 0.0
    finally:
        env.close()


if __name__ == "__main__":
    main()
