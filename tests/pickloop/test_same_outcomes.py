"""Same seeds, same picks: short simulated pick-loop runs pinned to the values they gave when recorded.

A change that alters how actions are checked, planned or executed (another yaw, another IK branch,
another trajectory) changes an outcome, a refusal or a motion phase's simulated duration and fails
here. Compute phases are wall-measured and are not pinned.
"""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path
from typing import NamedTuple

import numpy as np
import pytest

from adqn.actions import Primitive, make_action
from adqn.agents import HeuristicAgent, Observation, RankedActions
from adqn.pickloop import LoopConfig, PickLoop
from adqn.pickloop.report import build_report
from hardware.safety import SafeArm, SafetyConfig
from tests.pickloop import cell_view, sim_env
from tests.pickloop.test_loop_sim import run_cli


class Cycle(NamedTuple):
    """What one cycle did: outcome, (primitive, pixel, rotation), rank, refusal prefixes, physical phases."""

    outcome: str
    action: tuple[str, tuple[int, int], int] | None
    rank: int | None
    rejections: tuple[str, ...]
    phases: tuple[tuple[str, float], ...]


# `adqn pick-loop --agent heuristic --objects 4 --seed 0` (both fixed cameras, behind the safety layer).
# Cycles 2 and 3's closes were re-recorded (20-30 ms shorter) when the simulated jaws came to stall as
# their width stops changing, where an object sliding between them had kept both moving. Both runs were
# re-recorded when a pick came to count only once the jaws, closing past where they had held it over the
# bin, found it gone (the confirm phase): each next grasp opens the jaws from there.
HEURISTIC_4 = [
    Cycle(
        "picked",
        ("grasp", (169, 105), 5),
        0,
        (),
        (
            ("open", 0.0041667),
            ("approach", 0.8173522),
            ("descend", 0.6567987),
            ("close", 0.5958333),
            ("lift", 0.75),
            ("carry", 0.8518704),
            ("release", 0.5708333),
            ("confirm", 0.4833333),
        ),
    ),
    Cycle(
        "picked",
        ("grasp", (58, 145), 0),
        0,
        (),
        (
            ("open", 0.4833333),
            ("approach", 1.1244601),
            ("descend", 0.6567695),
            ("close", 0.6291667),
            ("lift", 0.75),
            ("carry", 1.0753727),
            ("release", 0.4666667),
            ("confirm", 0.4791667),
        ),
    ),
    Cycle(
        "picked",
        ("grasp", (130, 131), 7),
        0,
        (),
        (
            ("open", 0.4791667),
            ("approach", 0.9340049),
            ("descend", 0.6567813),
            ("close", 0.6166667),
            ("lift", 0.75),
            ("carry", 0.9457339),
            ("release", 0.5708333),
            ("confirm", 0.4),
        ),
    ),
    Cycle(
        "picked",
        ("grasp", (149, 75), 1),
        0,
        (),
        (
            ("open", 0.3958333),
            ("approach", 0.8294421),
            ("descend", 0.6567782),
            ("close", 0.4583333),
            ("lift", 0.75),
            ("carry", 0.7807708),
            ("release", 0.5125),
            ("confirm", 0.2916667),
        ),
    ),
    Cycle("clear", None, None, (), ()),
    Cycle("clear", None, None, (), ()),
]
# The heuristic's actions behind four that must be refused and, every third cycle, a shift (see Mixed).
# Its first grasp was re-recorded at rotation 2 (was 6, across sloped faces) when the heuristic came to
# close on standing faces instead; the cycles after it with it.
MIXED_4 = [
    Cycle(
        "picked",
        ("grasp", (162, 137), 2),
        4,
        (
            "target [0.2, 0.0, 0.03] m lies",
            "target z -0.0040 m is below th",
            "the push would end at [0.901, ",
            "target [1.25, 0.0, 0.03] m lie",
        ),
        (
            ("open", 0.0041667),
            ("approach", 0.9259593),
            ("descend", 0.6567805),
            ("close", 1.0708333),
            ("lift", 0.75),
            ("carry", 0.9005827),
            ("release", 0.5541667),
            ("confirm", 0.4916667),
        ),
    ),
    Cycle(
        "picked",
        ("grasp", (150, 98), 0),
        4,
        (
            "target [0.2, 0.0, 0.03] m lies",
            "target z -0.0150 m is below th",
            "the push would end at [0.901, ",
            "target [1.25, 0.0, 0.03] m lie",
        ),
        (
            ("open", 0.4916667),
            ("approach", 0.8244213),
            ("descend", 0.6567874),
            ("close", 0.3458333),
            ("lift", 0.75),
            ("carry", 0.83877),
            ("release", 0.3125),
            ("confirm", 0.2375),
        ),
    ),
    Cycle(
        "shifted",
        ("shift", (69, 86), 0),
        4,
        (
            "target [0.2, 0.0, 0.03] m lies",
            "target z -0.0270 m is below th",
            "the push would end at [0.901, ",
            "target [1.25, 0.0, 0.03] m lie",
        ),
        (
            ("close", 0.3416667),
            ("approach", 0.9739242),
            ("descend", 0.6567786),
            ("push", 0.5582576),
            ("retract", 0.6567764),
        ),
    ),
    Cycle(
        "missed",
        ("grasp", (135, 132), 6),
        5,
        (
            "target [0.2, 0.0, 0.03] m lies",
            "target z -0.0270 m is below th",
            "the push would end at [0.901, ",
            "target [1.25, 0.0, 0.03] m lie",
            "not executable: straight line ",
        ),
        (
            ("retreat", 1.035689),
            ("open", 0.5708333),
            ("open", 0.0041667),
            ("approach", 0.913235),
            ("descend", 0.6567872),
            ("close", 0.3833333),
            ("lift", 0.75),
            ("release", 0.5708333),
        ),
    ),
]


def _cycles(report: dict[str, object]) -> list[Cycle]:
    cycles = []
    for cycle in report["cycles"]:  # type: ignore[attr-defined]
        action = cycle["action"]
        cycles.append(
            Cycle(
                cycle["outcome"],
                None if action is None else (action["primitive"], tuple(action["pixel"]), action["rotation"]),
                cycle["rank"],
                tuple(rejection["reason"] for rejection in cycle["rejections"]),
                tuple(
                    (phase["name"], phase["duration_s"])
                    for phase in cycle["phases"]
                    if phase["kind"] in ("motion", "gripper")
                ),
            )
        )
    return cycles


def _assert_same(got: list[Cycle], pinned: list[Cycle]) -> None:
    assert len(got) == len(pinned)
    for index, (cycle, pin) in enumerate(zip(got, pinned, strict=True)):
        where = f"cycle {index}"
        assert (cycle.outcome, cycle.action, cycle.rank) == (pin.outcome, pin.action, pin.rank), where
        assert len(cycle.rejections) == len(pin.rejections), where
        for reason, prefix in zip(cycle.rejections, pin.rejections, strict=True):
            assert reason.startswith(prefix), where
        assert [name for name, _ in cycle.phases] == [name for name, _ in pin.phases], where
        for (name, duration), (_, expected) in zip(cycle.phases, pin.phases, strict=True):
            assert duration == pytest.approx(expected, abs=1e-6), f"{where}: {name}"


def test_the_heuristic_run_of_four_objects_is_unchanged(tmp_path: Path) -> None:
    report_path = tmp_path / "report.json"
    argv = [
        "--agent",
        "heuristic",
        "--objects",
        "4",
        "--seed",
        "0",
        "--report",
        str(report_path),
        "--quiet",
        "--serial",
    ]
    assert run_cli(argv) == 0
    report = json.loads(report_path.read_text())
    assert report["counts"]["picks"] == 4 and report["stop_reason"] == "clear"
    _assert_same(_cycles(report), HEURISTIC_4)


class Mixed:
    """The heuristic's ranked actions behind four the checks refuse, and every third cycle a shift."""

    name = "mixed"
    spec = None

    def __init__(self) -> None:
        self.inner = HeuristicAgent()
        self.calls = 0

    def act(self, observation: Observation, *, top_k: int = 10) -> RankedActions:
        good = self.inner.act(observation, top_k=top_k)
        spec, best = observation.heightmaps.spec, good.actions[0]
        self.calls += 1
        bad = [
            replace(best, position=np.array([0.2, 0.0, 0.03])),  # outside the workspace
            replace(best, position=best.position - np.array([0.0, 0.0, 0.05])),  # below the table
            make_action(Primitive.SHIFT, row=112, col=220, rotation=0, surface_height=0.0, spec=spec),
            replace(best, position=np.array([1.25, 0.0, 0.03])),  # out of reach
        ]
        if self.calls % 3 == 0:
            col = max(best.col - 20, 0)
            bad.append(
                make_action(Primitive.SHIFT, row=best.row, col=col, rotation=0, surface_height=0.0, spec=spec)
            )
        return RankedActions(bad + good.actions, good.inference_time, good.timings)


def test_refusals_shifts_and_misses_are_unchanged() -> None:
    with sim_env(objects=5, seed=3) as env:
        safety = SafeArm(
            env.cell.arm, SafetyConfig(), model=env.cell.model, table_height=env.cell.config.table_height
        )
        config = LoopConfig(cameras=("overhead",), max_actions=4, pipeline=False, blend=False)
        result = PickLoop(cell_view(env.cell, arm=safety), Mixed(), config).run()
    _assert_same(_cycles(build_report(result)), MIXED_4)
