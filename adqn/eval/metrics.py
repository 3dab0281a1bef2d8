"""Evaluation metrics, computed from per-action records of test runs.

Paper, section 4.3 and Table 2:
- grasp efficiency = sum of successful picks / sum of actions, over all runs;
- success rate = objects picked / objects to pick (Table 2: 133 of 147 objects -> 90.4 %), i.e. the
  per-object grasp success averaged over runs;
- mean time per action = simulated motion time + measured inference time;
- efficiency per hour = successful picks per hour = 3600 / mean time x grasp efficiency.
Inference time, unlike motion time, depends on how loaded the machine is while the benchmark runs. Given a
method's inference figure timed apart from the runs (:mod:`adqn.eval.inference_timing`), mean time and
picks per hour use it in place of the times measured during the runs, which are kept beside it.
Shifts: shifts per action, and the share of shifts that changed the scene (an object moved by more than
the simulator's threshold, ``adqn.sim.env.MOVED``, or left the workspace).
VPG (Zeng et al. 2018) on its hard cases:
- completion = share of runs that pick all N objects without more than 10 consecutive failed or
  no-change actions;
- grasp success = successful grasps / grasp attempts, averaged over completed runs;
- action efficiency = N / actions, averaged over completed runs.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np


@dataclass(frozen=True)
class ActionRecord:
    """One executed action of a test run."""

    primitive: str  # "shift" | "grasp"
    success: bool  # grasp: object picked; shift: scene changed
    motion_time: float  # simulated seconds
    inference_time: float  # measured seconds
    scene_changed: bool | None = None  # None where not recorded (then a shift's success says it)

    @property
    def changed_scene(self) -> bool:
        """Whether the action moved an object beyond the simulator's threshold."""
        return self.success if self.scene_changed is None else self.scene_changed


@dataclass
class RunRecord:
    """One run of one test case."""

    case: str
    objects: int  # objects to pick (m)
    actions: list[ActionRecord] = field(default_factory=list)
    objects_lost: int = 0  # pushed out of the workspace or dropped outside the bin
    seed: int = 0
    run: int = 0  # index of the run within its case: run k of every case makes up one pass
    # Failed grasps at a spot where two grasps had already failed in a row (adqn.agents.memory).
    repeated_failures: int = 0

    @property
    def picks(self) -> int:
        """Successful grasps."""
        return sum(1 for a in self.actions if a.primitive == "grasp" and a.success)

    @property
    def grasp_attempts(self) -> int:
        """Grasps tried."""
        return sum(1 for a in self.actions if a.primitive == "grasp")

    def vpg_completed(self, max_consecutive_failures: int = 10) -> bool:
        """VPG's completion: all objects picked without more than N consecutive failed/no-change actions."""
        streak = 0
        for a in self.actions:
            streak = 0 if a.success else streak + 1
            if streak > max_consecutive_failures:
                return False
        return self.picks >= self.objects


@dataclass(frozen=True)
class MethodMetrics:
    """Table 2's row for one method, plus VPG's metrics and the spread over runs."""

    method: str
    runs: int
    actions: int
    objects_total: int
    objects_picked_per_runset: float  # picks summed over cases, averaged over the runs of each case
    success_rate: float
    grasp_efficiency: float
    mean_time_per_action: float
    mean_motion_time: float
    mean_inference_time: float
    picks_per_hour: float
    objects_lost: int
    vpg_completion: float
    vpg_grasp_success: float
    vpg_action_efficiency: float
    shifts: int = 0
    shifts_per_action: float = 0.0
    shifts_changed_scene: float = 0.0  # share of the shifts; 0 without shifts
    mean_inference_time_in_runs: float = 0.0  # measured during the runs, under the benchmark's own load
    inference_timed_apart: bool = False  # mean_inference_time is a figure timed apart from the runs
    repeated_failures: int = 0  # summed over the runs (see RunRecord.repeated_failures)
    runs_with_repeated_failures: int = 0

    def to_dict(self) -> dict[str, float | int | str]:
        """Plain-JSON form."""
        return dict(vars(self))


def shift_share_changed(actions: Sequence[ActionRecord]) -> float:
    """The share of the shifts among ``actions`` that changed the scene (0 without shifts)."""
    shifts = [a for a in actions if a.primitive == "shift"]
    return sum(a.changed_scene for a in shifts) / len(shifts) if shifts else 0.0


def compute_metrics(
    method: str, runs: Sequence[RunRecord], *, inference_time: float | None = None
) -> MethodMetrics:
    """Table 2 and VPG metrics over all runs of one method.

    Args:
        method: the method's name.
        runs: its runs.
        inference_time: seconds per decision timed apart from the runs; None uses the times measured
            during the runs.

    Raises:
        ValueError: when there are no runs.
    """
    if not runs:
        raise ValueError(f"no runs to compute metrics from for {method!r}")
    actions = [a for r in runs for a in r.actions]
    n_actions = len(actions)
    picks = sum(r.picks for r in runs)
    by_case: dict[str, list[RunRecord]] = {}
    for r in runs:
        by_case.setdefault(r.case, []).append(r)
    objects_total = sum(rs[0].objects for rs in by_case.values())
    picked_per_runset = sum(float(np.mean([r.picks for r in rs])) for rs in by_case.values())
    motion = float(np.mean([a.motion_time for a in actions])) if actions else 0.0
    in_runs = float(np.mean([a.inference_time for a in actions])) if actions else 0.0
    inference = in_runs if inference_time is None else inference_time
    mean_time = motion + inference
    shifts = sum(1 for a in actions if a.primitive == "shift")
    efficiency = picks / n_actions if n_actions else 0.0
    completed = [r for r in runs if r.vpg_completed()]
    return MethodMetrics(
        method=method,
        runs=len(runs),
        actions=n_actions,
        objects_total=objects_total,
        objects_picked_per_runset=picked_per_runset,
        success_rate=picked_per_runset / objects_total if objects_total else 0.0,
        grasp_efficiency=efficiency,
        mean_time_per_action=mean_time,
        mean_motion_time=motion,
        mean_inference_time=inference,
        picks_per_hour=3600.0 / mean_time * efficiency if mean_time > 0 else 0.0,
        objects_lost=sum(r.objects_lost for r in runs),
        vpg_completion=len(completed) / len(runs),
        vpg_grasp_success=(
            float(np.mean([r.picks / r.grasp_attempts if r.grasp_attempts else 0.0 for r in completed]))
            if completed
            else 0.0
        ),
        vpg_action_efficiency=(
            float(np.mean([r.objects / len(r.actions) for r in completed])) if completed else 0.0
        ),
        shifts=shifts,
        shifts_per_action=shifts / n_actions if n_actions else 0.0,
        shifts_changed_scene=shift_share_changed(actions),
        mean_inference_time_in_runs=in_runs,
        inference_timed_apart=inference_time is not None,
        **_repeats(runs),
    )


def _repeats(runs: Sequence[RunRecord]) -> dict[str, int]:
    """Repeated failed grasps at one spot: all of them, and the runs with any."""
    return {
        "repeated_failures": sum(r.repeated_failures for r in runs),
        "runs_with_repeated_failures": sum(1 for r in runs if r.repeated_failures),
    }


def passes(runs: Sequence[RunRecord]) -> dict[int, list[RunRecord]]:
    """The runs grouped by run index, in index order: pass k is run k of every case."""
    grouped: dict[int, list[RunRecord]] = {}
    for r in runs:
        grouped.setdefault(r.run, []).append(r)
    return dict(sorted(grouped.items()))


def picks_per_hour_by_run(
    runs: Sequence[RunRecord], *, inference_time: float | None = None
) -> dict[int, float]:
    """Successful picks per hour of each pass over the cases (all runs with the same run index).

    The spread of these values is the "+-" of Table 2's efficiency row. ``inference_time``: as in
    :func:`compute_metrics`.
    """
    rates = {}
    for index, group in passes(runs).items():
        actions = [a for r in group for a in r.actions]
        seconds = sum(
            a.motion_time + (a.inference_time if inference_time is None else inference_time) for a in actions
        )
        rates[index] = 3600.0 * sum(r.picks for r in group) / seconds if seconds > 0 else 0.0
    return rates


def success_rate_by_run(runs: Sequence[RunRecord]) -> dict[int, float]:
    """Objects picked / objects to pick of each pass over the cases (all runs with the same run index).

    Their spread is the noise across seeds of Table 2's success rate.
    """
    return {
        index: sum(r.picks for r in group) / total if (total := sum(r.objects for r in group)) else 0.0
        for index, group in passes(runs).items()
    }
