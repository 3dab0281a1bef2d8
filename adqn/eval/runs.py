"""One evaluation run as it is recorded: its executed steps, its end, and the runs.jsonl form of both."""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal

import numpy as np
from numpy.typing import NDArray

from adqn.eval.cases import Suite
from adqn.eval.metrics import ActionRecord, RunRecord

if TYPE_CHECKING:  # the simulator is not needed to read a log
    from adqn.actions import Action
    from adqn.sim.env import StepResult

EndReason = Literal["cleared", "workspace-empty", "action-limit", "stalled", "no-action", "sim-error"]


@dataclass(frozen=True)
class StepLog:
    """One executed action of a run, for the per-run log."""

    primitive: str
    success: bool
    pixel: tuple[int, int]
    rotation: int
    score: float
    sim_time: float
    inference_time: float
    objects_left: int
    objects_lost: int
    error: str | None
    scene_changed: bool | None = None  # an object moved beyond the simulator's threshold; None: not known
    picked_object: int | None = None  # the picked object's place in the case's scene; None: none or unknown


@dataclass
class RunOutcome:
    """Everything one run produced."""

    method: str
    suite: Suite
    case_index: int
    record: RunRecord
    end: EndReason
    steps: list[StepLog] = field(default_factory=list)
    frames: list[NDArray[np.uint8]] = field(default_factory=list)
    error: str | None = None  # why the simulator gave up, when ``end`` is "sim-error"
    # Each scene object's shape family (adqn.sim.families), None for one of no family; empty: not known.
    object_families: tuple[str | None, ...] = ()

    def to_dict(self) -> dict[str, object]:
        """Plain-JSON form of the run (pictures left out)."""
        r = self.record
        return {
            "method": self.method,
            "suite": self.suite,
            "case": r.case,
            "run": r.run,
            "seed": r.seed,
            "objects": r.objects,
            "picks": r.picks,
            "actions": len(r.actions),
            "objects_lost": r.objects_lost,
            "repeated_failures": r.repeated_failures,
            "end": self.end,
            "error": self.error,
            "object_families": list(self.object_families),
            "steps": [vars(s) | {"pixel": list(s.pixel)} for s in self.steps],
        }


def read_run_records(path: Path) -> dict[tuple[str, str], list[RunRecord]]:
    """The runs of a runs.jsonl (as :meth:`RunOutcome.to_dict` wrote them) by (suite, method)."""
    grouped: dict[tuple[str, str], list[RunRecord]] = {}
    for outcome in read_run_outcomes(path):
        grouped.setdefault((outcome.suite, outcome.method), []).append(outcome.record)
    return grouped


def read_run_outcomes(path: Path) -> list[RunOutcome]:
    """Every run of a runs.jsonl, in file order, without pictures; a run's case index is not in the log and
    reads as -1 (:func:`adqn.eval.recorded.recorded_outcomes` sets it from the cases)."""
    return [run_outcome(json.loads(line)) for line in path.read_text().splitlines() if line.strip()]


def run_outcome(run: dict[str, Any]) -> RunOutcome:
    """A run from its :meth:`RunOutcome.to_dict` form (case index -1, no pictures)."""
    steps = [step_from_dict(s) for s in run["steps"]]
    record = RunRecord(
        case=run["case"],
        objects=int(run["objects"]),
        actions=[
            ActionRecord(s.primitive, s.success, s.sim_time, s.inference_time, scene_changed=s.scene_changed)
            for s in steps
        ],
        objects_lost=int(run["objects_lost"]),
        seed=int(run["seed"]),
        run=int(run["run"]),
        repeated_failures=int(run.get("repeated_failures", 0)),  # absent from older logs
    )
    families = tuple(run.get("object_families") or ())
    return RunOutcome(
        run["method"],
        run["suite"],
        -1,
        record,
        run["end"],
        steps,
        error=run.get("error"),
        object_families=families,
    )


def step_from_dict(step: dict[str, Any]) -> StepLog:
    """A step from its runs.jsonl form; logs written before ``scene_changed`` was recorded read None, and a
    shift's success then says whether the scene changed."""
    changed = step.get("scene_changed")
    picked = step.get("picked_object")
    return StepLog(
        primitive=step["primitive"],
        success=bool(step["success"]),
        pixel=(int(step["pixel"][0]), int(step["pixel"][1])),
        rotation=int(step["rotation"]),
        score=float(step["score"]),
        sim_time=float(step["sim_time"]),
        inference_time=float(step["inference_time"]),
        objects_left=int(step["objects_left"]),
        objects_lost=int(step["objects_lost"]),
        error=step.get("error"),
        scene_changed=None if changed is None else bool(changed),
        picked_object=None if picked is None else int(picked),
    )


def action_record(action: Action, result: StepResult, inference_time: float) -> ActionRecord:
    """An executed action as the metrics count it."""
    return ActionRecord(
        action.primitive.value,
        result.success,
        result.sim_time,
        inference_time,
        scene_changed=result.scene_changed,
    )


def step_log(action: Action, result: StepResult, inference_time: float, picked: int | None) -> StepLog:
    """An executed action as the run's log keeps it; ``picked``: the picked object's place in the scene."""
    return StepLog(
        primitive=action.primitive.value,
        success=result.success,
        pixel=(int(action.row), int(action.col)),
        rotation=int(action.rotation),
        score=float(action.score),
        sim_time=float(result.sim_time),
        inference_time=float(inference_time),
        objects_left=result.objects_left,
        objects_lost=result.objects_lost,
        error=result.error,
        scene_changed=bool(result.scene_changed),
        picked_object=picked,
    )
