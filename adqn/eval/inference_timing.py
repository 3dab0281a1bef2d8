"""Each method's decision time, timed apart from the benchmark's runs.

The runs execute in parallel worker processes on a machine that may be busy with other work, so the
inference times they record say as much about the load as about the method. Table 2's mean time and picks
per hour instead use one figure per method, timed in the benchmark's own process before any worker starts:
every method decides on the same fixed observation (the first case as loaded into a fresh cell), a few
times after a warm-up, back to back, and the median counts. The motion time stays the simulated one.
"""

from __future__ import annotations

import os
import statistics
from collections.abc import Sequence
from dataclasses import dataclass

from adqn.agents import AgentSpec, Observation, make_agent
from adqn.cpu import read_cpu_info
from adqn.eval.cases import EvalCase
from adqn.perception.grid import HeightmapSpec
from adqn.perception.heightmap import make_heightmaps
from adqn.sim.env import SimEnv
from hardware.config import CellConfig

HOW = (
    "median of {repeats} timed decisions (after {warmup} untimed) on one fixed observation (case {case}, "
    "seed {seed}), every method back to back in the benchmark's own process, apart from the runs, "
    "{threads} inference thread(s)"
)


@dataclass(frozen=True)
class InferenceTiming:
    """One method's decision time.

    Attributes:
        method: the method's name.
        seconds: the median decision time, s (what Table 2 uses).
        samples: every timed decision, s.
    """

    method: str
    seconds: float
    samples: tuple[float, ...]

    def to_dict(self) -> dict[str, object]:
        """Plain-JSON form."""
        return {"seconds": self.seconds, "samples": list(self.samples)}


@dataclass(frozen=True)
class TimingConfig:
    """How the decision times are measured.

    Attributes:
        repeats: timed decisions per method (the median counts).
        warmup: untimed decisions first (a model's first call allocates and compiles).
        seed: camera-noise seed of the observation.
        threads: inference threads of a model, as in the runs (None: the runtime's default).
        cameras: the cameras that observe.
        top_k: actions ranked per decision, as in the runs.
    """

    repeats: int = 7
    warmup: int = 1
    seed: int = 0
    threads: int | None = None
    cameras: tuple[str, ...] = ("overhead", "oblique")
    top_k: int = 10

    def __post_init__(self) -> None:
        if self.repeats < 1 or self.warmup < 0:
            raise ValueError(f"repeats must be at least 1 and warmup at least 0, got {self}")


def time_inference(
    methods: Sequence[AgentSpec], case: EvalCase, config: TimingConfig, *, cell: CellConfig
) -> tuple[dict[str, InferenceTiming], dict[str, object]]:
    """Time each method's decision on ``case`` as first observed.

    Args:
        methods: prepared methods (their model grids known).
        case: the case whose first observation every method decides on.
        config: repeats, seed, threads.
        cell: the simulated cell.

    Returns:
        The timing of each method by name, and how they were measured (for results.json and the report).
    """
    timings = {}
    scenes: dict[HeightmapSpec, tuple[SimEnv, Observation]] = {}
    try:
        for method in methods:
            spec = method.spec or HeightmapSpec.from_workspace(cell.workspace)
            if spec not in scenes:
                scenes[spec] = _observe(case, spec, config, cell)
            env, observation = scenes[spec]
            agent = make_agent(method, seed=config.seed, threads=config.threads)
            bind = getattr(agent, "bind", None)
            if callable(bind):  # a privileged agent (an oracle) reads the object poses of that same scene
                bind(env)
            for _ in range(config.warmup):
                agent.act(observation, top_k=config.top_k)
            samples = tuple(
                agent.act(observation, top_k=config.top_k).inference_time for _ in range(config.repeats)
            )
            timings[method.name] = InferenceTiming(method.name, statistics.median(samples), samples)
    finally:
        for env, _ in scenes.values():
            env.close()
    threads = "the runtime's default" if config.threads is None else str(config.threads)
    how: dict[str, object] = {
        "method": HOW.format(
            repeats=config.repeats, warmup=config.warmup, case=case.name, seed=config.seed, threads=threads
        ),
        "cpu": read_cpu_info().model,
        "load_average_1min": os.getloadavg()[0],
    }
    return timings, how


def _observe(
    case: EvalCase, spec: HeightmapSpec, config: TimingConfig, cell: CellConfig
) -> tuple[SimEnv, Observation]:
    """A fresh cell holding ``case`` as loaded, and its first observation as a run sees it (the caller
    closes the cell)."""
    env = SimEnv(cell, spec, cameras=config.cameras, split="test", seed=config.seed, carry_to_bin=True)
    try:
        env.reset(scene=case.scene)
        views = env.capture()
        return env, Observation(views, make_heightmaps(views, env.spec))
    except BaseException:
        env.close()
        raise
