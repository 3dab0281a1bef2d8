"""Metrics from a hand-made log equal hand-computed values."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from adqn.eval.metrics import ActionRecord, RunRecord, compute_metrics, picks_per_hour_by_run
from adqn.eval.runs import read_run_records


def _a(primitive: str, success: bool, motion: float = 10.0, inference: float = 0.5) -> ActionRecord:
    return ActionRecord(primitive=primitive, success=success, motion_time=motion, inference_time=inference)


def _runs() -> list[RunRecord]:
    # Case A (2 objects), two runs; case B (3 objects), one run.
    a1 = RunRecord("A", 2, [_a("grasp", True), _a("grasp", True)])
    a2 = RunRecord("A", 2, [_a("shift", True), _a("grasp", False), _a("grasp", True), _a("grasp", False)])
    b1 = RunRecord("B", 3, [_a("grasp", True, motion=12.0), _a("grasp", True), _a("grasp", True)])
    return [a1, a2, b1]


def test_table2_metrics_match_hand_computation() -> None:
    m = compute_metrics("demo", _runs())
    assert m.runs == 3
    assert m.actions == 9
    # picks: 2 + 1 + 3 = 6 over 9 actions.
    assert m.grasp_efficiency == pytest.approx(6 / 9)
    # objects: case A mean picks (2 + 1) / 2 = 1.5, case B 3 -> 4.5 of 2 + 3 = 5 objects.
    assert m.objects_total == 5
    assert m.objects_picked_per_runset == pytest.approx(4.5)
    assert m.success_rate == pytest.approx(0.9)
    # mean motion time: (8 * 10 + 12) / 9; inference 0.5.
    assert m.mean_motion_time == pytest.approx(92 / 9)
    assert m.mean_time_per_action == pytest.approx(92 / 9 + 0.5)
    assert m.picks_per_hour == pytest.approx(3600 / (92 / 9 + 0.5) * 6 / 9)


def test_vpg_metrics_over_completed_runs_only() -> None:
    m = compute_metrics("demo", _runs())
    # a2 picked 1 of 2 -> not completed; a1 and b1 completed.
    assert m.vpg_completion == pytest.approx(2 / 3)
    assert m.vpg_grasp_success == pytest.approx(1.0)  # 2/2 and 3/3
    assert m.vpg_action_efficiency == pytest.approx(1.0)  # 2/2 and 3/3


def test_vpg_completion_fails_after_eleven_consecutive_failures() -> None:
    actions = [_a("grasp", False)] * 11 + [_a("grasp", True)]
    assert not RunRecord("C", 1, actions).vpg_completed()
    assert RunRecord("C", 1, [_a("grasp", False)] * 10 + [_a("grasp", True)]).vpg_completed()


def test_no_runs_is_an_error() -> None:
    with pytest.raises(ValueError, match="no runs"):
        compute_metrics("demo", [])


def test_shifts_per_action_and_the_share_that_changed_the_scene_from_a_runs_log(tmp_path: Path) -> None:
    def step(primitive: str, success: bool, **extra: object) -> dict[str, object]:
        return {
            "primitive": primitive,
            "success": success,
            "pixel": [0, 0],
            "rotation": 0,
            "score": 1.0,
            "sim_time": 10.0,
            "inference_time": 0.5,
            "objects_left": 1,
            "objects_lost": 0,
            **extra,
        }

    runs = [
        # Recorded: a shift that moved nothing, one that did, and a failed grasp that still moved things.
        [
            step("shift", False, scene_changed=False),
            step("shift", True, scene_changed=True),
            step("grasp", False, scene_changed=True),
            step("grasp", True, scene_changed=True),
        ],
        # Written before scene_changed was recorded: a shift's success is the scene having changed.
        [step("shift", True), step("shift", False), step("grasp", True)],
    ]
    lines = [
        json.dumps(
            {
                "suite": "packed",
                "method": "m",
                "case": f"c{i}",
                "run": 0,
                "seed": 0,
                "objects": 2,
                "objects_lost": 0,
                "end": "action-limit",
                "steps": steps,
            }
        )
        for i, steps in enumerate(runs)
    ]
    (tmp_path / "runs.jsonl").write_text("\n".join(lines) + "\n")
    records = read_run_records(tmp_path / "runs.jsonl")[("packed", "m")]
    m = compute_metrics("m", records)
    assert (m.shifts, m.actions) == (4, 7)
    assert m.shifts_per_action == pytest.approx(4 / 7)
    assert m.shifts_changed_scene == pytest.approx(2 / 4)  # the changed grasp is no shift
    assert compute_metrics("m", [RunRecord("g", 1, [_a("grasp", True)])]).shifts_changed_scene == 0.0


def test_a_timed_inference_figure_replaces_the_times_measured_in_the_runs() -> None:
    runs = _runs()  # every action measured 0.5 s of inference in its run
    m = compute_metrics("demo", runs, inference_time=0.1)
    assert m.inference_timed_apart and m.mean_inference_time == 0.1
    assert m.mean_inference_time_in_runs == pytest.approx(0.5)
    assert m.mean_time_per_action == pytest.approx(92 / 9 + 0.1)
    assert m.picks_per_hour == pytest.approx(3600 / (92 / 9 + 0.1) * 6 / 9)
    untimed = compute_metrics("demo", runs)
    assert not untimed.inference_timed_apart and untimed.mean_inference_time == pytest.approx(0.5)
    # One pass (run 0) of 6 picks over 92 s of motion and 9 decisions.
    assert picks_per_hour_by_run(runs, inference_time=0.1) == {0: pytest.approx(3600 * 6 / (92 + 0.9))}
