"""The pick loop on the simulated cell: clearing a scene through the CLI; each fault ends as designed."""

from __future__ import annotations

import argparse
import json
import os
import signal
from dataclasses import replace
from pathlib import Path

import cv2
import numpy as np
import pytest

from adqn.actions import Primitive, make_action
from adqn.agents import HeuristicAgent, Observation, RankedActions
from adqn.cli import pick_loop
from adqn.perception.heightmap import make_heightmaps
from adqn.pickloop import LoopConfig, Outcome, PickLoop, StopReason
from adqn.pickloop.record import SimJudge, load_cycle
from adqn.pickloop.report import build_report, write_report
from hardware.safety import SafeArm, SafetyConfig
from tests.pickloop import EmptyDepthCamera, FaultyArm, HookedGripper, cell_view, sim_env

OVERHEAD = ("overhead",)


def run_cli(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(prog="adqn")
    pick_loop.register(parser.add_subparsers())
    args = parser.parse_args(["pick-loop", *argv])
    return int(args.func(args))


def test_the_heuristic_clears_three_objects_and_the_report_adds_up(tmp_path: Path) -> None:
    report_path, record = tmp_path / "run" / "report.json", tmp_path / "record"
    argv = ["--objects", "3", "--seed", "1", "--agent", "heuristic", "--blend", "--report", str(report_path)]
    assert run_cli([*argv, "--record", str(record), "--quiet"]) == 0
    report = json.loads(report_path.read_text())
    assert report["stop_reason"] == "clear"
    judge, n = report["judge"], report["counts"]
    assert judge["objects"] == 3 and judge["in_workspace"] == 0
    # The gripper's own verification (held after the lift and still over the bin) agrees with the
    # simulator's facts: every pick it counted lies in the bin, every drop it counted does not.
    assert n["picks"] == judge["in_bin"] >= 2
    assert n["drops"] == judge["lost"]
    assert n["cycles"] == len(report["cycles"])
    assert report["cycles"][-1]["outcome"] == report["cycles"][-2]["outcome"] == "clear"
    # Every second is in exactly one phase: phases, cycles and the total agree.
    phase_sum = sum(phase["total_s"] for phase in report["phases"].values())
    cycle_sum = sum(cycle["duration_s"] for cycle in report["cycles"])
    assert phase_sum == pytest.approx(report["total_s"]) == pytest.approx(cycle_sum)
    assert sum(report["kinds_s"].values()) == pytest.approx(report["total_s"])
    # Motion and gripper times are what the simulated clock really ran (each within a 1/240 s step).
    physical = [p for c in report["cycles"] for p in c["phases"] if p["kind"] in ("motion", "gripper")]
    assert report["physical_s"] == pytest.approx(sum(p["duration_s"] for p in physical))
    # The jaws open during the end of each carry: that much of the release ran beside the motion.
    beside = sum(p["overlap_s"] for p in physical)
    assert beside > 0.0
    assert abs(report["cell_clock_s"] - (report["physical_s"] - beside)) <= len(physical) / 240
    assert report["serial"]["total_s"] == pytest.approx(report["total_s"])
    assert report["picks_per_hour"] == pytest.approx(n["picks"] / report["pipelined"]["total_s"] * 3600)
    assert report["bound"]["total_s"] < report["pipelined"]["total_s"] < report["serial"]["total_s"]
    assert report["pipelined"]["hidden_s"] == pytest.approx(
        report["serial"]["total_s"] - report["pipelined"]["total_s"]
    )
    for name in (
        "capture",
        "perception",
        "inference",
        "check",
        "approach",
        "close",
        "lift",
        "verify",
        "carry",
    ):
        assert name in report["phases"]
    # Capture counts a D435's frame time (2 cameras x 1/30 s), not the simulator's rendering.
    assert report["phases"]["capture"]["mean_s"] == pytest.approx(2 / 30)
    assert "picks per hour" in report_path.with_suffix(".md").read_text()
    # The clocks are labelled: picks per hour on the cell timeline, the simulated clock, wall time apart.
    clock = report["clock"]
    assert clock["picks_per_hour_basis"] == "t_cell_pipelined_s" and clock["simulated"] is True
    assert clock["t_cell_s"] == pytest.approx(report["total_s"])
    assert clock["cell_clock_s"] == report["cell_clock_s"] and clock["wall_s"] == report["wall_time_s"]
    # The two pictures lie beside the report, named after it.
    for name, size in (("report-timeline.png", (1000, 550)), ("report-rate.png", (800, 450))):
        picture = cv2.imread(str(report_path.parent / name))
        assert picture is not None and picture.shape[:2] == size[::-1], name
        assert picture.std() > 10  # bars and curves drawn, not a blank canvas

    first = load_cycle(record / "cycle_0000")
    assert first.record["outcome"] == report["cycles"][0]["outcome"]
    assert first.record["action"] == report["cycles"][0]["action"]
    assert [frame.camera for frame in first.frames] == ["overhead", "oblique"]
    assert first.heightmaps is not None
    # The recorded frames replay offline into the heightmaps the loop saw (depth PNG: 0.1 mm steps).
    replayed = make_heightmaps(first.frames, first.heightmaps.spec)
    close = np.abs(replayed.depth - first.heightmaps.depth) < 0.002
    assert close.mean() > 0.99
    depth = cv2.imread(str(record / "cycle_0000" / "overhead_depth.png"), cv2.IMREAD_UNCHANGED)
    assert depth is not None and depth.dtype == np.uint16
    assert (record / "cycle_0000" / "actions.png").is_file()
    assert len((record / "cycles.jsonl").read_text().splitlines()) == n["cycles"]


class MissFirst:
    """Grasps an empty patch of table first, then lets the heuristic decide."""

    name = "miss-first"
    spec = None

    def __init__(self) -> None:
        self.calls = 0
        self.heuristic = HeuristicAgent()

    def act(self, observation: Observation, *, top_k: int = 10) -> RankedActions:
        self.calls += 1
        if self.calls > 1:
            return self.heuristic.act(observation, top_k=top_k)
        hm = observation.heightmaps
        free = (hm.depth < 0.005).astype(np.uint8)
        free[:30], free[-30:], free[:, :30], free[:, -30:] = 0, 0, 0, 0  # stay well inside the workspace
        row, col = np.unravel_index(np.argmax(cv2.distanceTransform(free, cv2.DIST_L2, 5)), free.shape)
        action = make_action(
            Primitive.GRASP, row=int(row), col=int(col), rotation=0, surface_height=0.0, spec=hm.spec
        )
        return RankedActions([action])


@pytest.mark.parametrize("blend", [False, True])
def test_a_grasp_that_closes_on_nothing_is_counted_and_the_loop_goes_on(blend: bool) -> None:
    with sim_env(objects=1, seed=2) as env:
        # Behind the safety layer, as on a real cell: every motion, the retreat included, must pass it.
        safe = SafeArm(env.cell.arm, SafetyConfig(), model=env.cell.model)
        cell = cell_view(env.cell, arm=safe)
        config = LoopConfig(cameras=OVERHEAD, blend=blend)
        loop = PickLoop(cell, MissFirst(), config, judge=SimJudge(env))
        result = loop.run()
    cycles = result.timeline.cycles
    assert cycles[0].outcome is Outcome.MISSED
    assert cycles[0].gripper_width is not None and cycles[0].gripper_width < 0.004
    if blend:
        # Read as the lift hands over to the carry, the empty jaws ride on to the bin and open there;
        # the next observation was captured on the way, once the arm had left the camera's view.
        assert [p.name for p in cycles[0].phases][-3:] == ["verify", "carry", "release"]
        assert cycles[0].phases[-2].clear_from is not None
        assert cycles[1].phases[0].name == "capture"
        assert cycles[1].phases[0].start is not None
        assert cycles[1].phases[0].start < result.timeline.ends[0]
    else:
        assert [p.name for p in cycles[0].phases][-2:] == ["verify", "release"]
        # Out of the camera's view (parked above the bin) before looking again.
        assert [p.name for p in cycles[1].phases][:3] == ["retreat", "open", "capture"]
        assert cycles[1].phases[0].clear_from is not None
    assert result.timeline.count(Outcome.PICKED) == 1
    assert result.stop_reason is StopReason.CLEAR
    # The heuristic's own grasps may slip too (contact physics): every miss counts, the planted one first.
    misses = sum(c.outcome is Outcome.MISSED for c in cycles)
    report = build_report(result)
    assert report["counts"]["grasp_failures"] == misses >= 1
    assert report["grasp_success"] == pytest.approx(1 / (1 + misses))
    assert report["judge"]["in_bin"] == 1


def test_an_empty_depth_image_is_observed_again() -> None:
    with sim_env(objects=1, seed=2) as env:
        camera = EmptyDepthCamera(env.cell.cameras["overhead"], failures=1)
        cell = cell_view(env.cell, cameras={"overhead": camera})
        result = PickLoop(cell, HeuristicAgent(), LoopConfig(cameras=OVERHEAD, max_actions=1)).run()
    first, second = result.timeline.cycles[:2]
    assert first.outcome is Outcome.BAD_OBSERVATION
    assert "0 of 1 frames had valid depth" in str(first.detail)
    assert [p.kind.value for p in first.phases] == ["capture", "compute"]  # nothing moved
    assert second.acted
    assert result.stop_reason is StopReason.MAX_ACTIONS


def test_a_camera_that_never_sees_depth_stops_the_loop_with_a_report(tmp_path: Path) -> None:
    with sim_env(objects=1, seed=2) as env:
        camera = EmptyDepthCamera(env.cell.cameras["overhead"], failures=100)
        cell = cell_view(env.cell, cameras={"overhead": camera})
        config = LoopConfig(cameras=OVERHEAD, max_bad_observations=2)
        result = PickLoop(cell, HeuristicAgent(), config).run()
    assert result.stop_reason is StopReason.NO_OBSERVATION
    assert camera.captures == 3
    assert all(cycle.outcome is Outcome.BAD_OBSERVATION for cycle in result.timeline.cycles)
    path = write_report(build_report(result), tmp_path / "report.json")
    report = json.loads(path.read_text())
    assert report["stop_reason"] == "no_observation" and report["counts"]["actions"] == 0
    assert report["picks_per_hour"] == 0.0


def test_ctrl_c_during_a_grasp_finishes_the_pick_then_stops() -> None:
    # Whatever SIGINT did before (a shell may start background jobs with it ignored), it does again after.
    before = signal.getsignal(signal.SIGINT)
    with sim_env(objects=2, seed=1) as env:
        sent: list[bool] = []

        def interrupt() -> None:
            if not sent:
                sent.append(True)
                os.kill(os.getpid(), signal.SIGINT)

        cell = cell_view(env.cell, gripper=HookedGripper(env.cell.gripper, interrupt))
        loop = PickLoop(cell, HeuristicAgent(), LoopConfig(cameras=OVERHEAD), judge=SimJudge(env))
        result = loop.run()
        assert not env.cell.gripper.state().object_detected
    assert sent
    assert result.stop_reason is StopReason.INTERRUPTED
    assert len(result.timeline.cycles) == 1
    assert result.timeline.cycles[0].outcome is Outcome.PICKED  # the motion in progress was completed
    assert result.judge is not None and result.judge["in_bin"] == 1
    assert signal.getsignal(signal.SIGINT) is before


def test_a_robot_fault_stops_the_loop_and_is_reported() -> None:
    with sim_env(objects=1, seed=2) as env:
        arm = FaultyArm(env.cell.arm, fail_at=1)
        result = PickLoop(cell_view(env.cell, arm=arm), HeuristicAgent(), LoopConfig(cameras=OVERHEAD)).run()
    assert result.stop_reason is StopReason.HARDWARE_FAULT
    assert "torque limit" in result.stop_detail
    assert arm.stops == 1
    (cycle,) = result.timeline.cycles
    assert cycle.outcome is Outcome.FAULT
    assert build_report(result)["stop_reason"] == "hardware_fault"


class OutsideOnly:
    """Proposes only grasps outside the workspace."""

    name = "outside"
    spec = None

    def act(self, observation: Observation, *, top_k: int = 10) -> RankedActions:
        action = make_action(
            Primitive.GRASP, row=5, col=5, rotation=0, surface_height=0.02, spec=observation.heightmaps.spec
        )
        moved = replace(action, position=action.position - np.array([0.2, 0.0, 0.0]))
        return RankedActions([moved, moved])


def test_no_valid_action_re_observes_then_stops() -> None:
    with sim_env(objects=1, seed=2) as env:
        result = PickLoop(
            env.cell, OutsideOnly(), LoopConfig(cameras=OVERHEAD, max_idle_observations=2)
        ).run()
    assert result.stop_reason is StopReason.NO_VALID_ACTION
    assert [cycle.outcome for cycle in result.timeline.cycles] == [Outcome.NO_ACTION] * 2
    assert all(len(cycle.rejections) == 2 for cycle in result.timeline.cycles)
    assert result.timeline.actions == 0


def test_with_the_wrist_camera_the_arm_observes_from_its_pose_and_nothing_overlaps() -> None:
    # The default observation posture shows the wrist camera 42 % of the workspace.
    config = LoopConfig(cameras=("wrist",), max_picks=1, min_coverage=0.3)
    with sim_env(objects=2, seed=1) as env:
        result = PickLoop(env.cell, HeuristicAgent(), config).run()
    assert result.stop_reason is StopReason.PICKS
    assert not result.pipelining
    cycle = result.timeline.cycles[-1]
    assert cycle.outcome is Outcome.PICKED
    assert [p.name for p in cycle.phases][:2] == ["observe", "capture"]
    # No capture or compute ran beside the motion; only the jaws opened during the carries' ends.
    phases = [phase for cycle in result.timeline.cycles for phase in cycle.phases]
    assert all(phase.overlap == 0.0 for phase in phases if phase.name != "release")
    totals = result.timeline.totals()
    assert totals.hidden == pytest.approx(sum(phase.overlap for phase in phases))


def test_with_no_decider_named_the_shipped_model_runs(caplog: pytest.LogCaptureFixture) -> None:
    parser = argparse.ArgumentParser(prog="adqn")
    pick_loop.register(parser.add_subparsers())
    args = parser.parse_args(["pick-loop"])
    with caplog.at_level("INFO", logger="adqn.cli.pick_loop"):
        agent = pick_loop._agent(args)
        spec = agent.spec
    assert args.model == pick_loop.SHIPPED_MODEL and spec is not None
    assert agent.name.startswith("predictor:adqn@")
    assert "shipped ADQN model" in caplog.text


def test_without_the_shipped_model_the_heuristic_runs_and_says_so(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, caplog: pytest.LogCaptureFixture
) -> None:
    monkeypatch.setattr(pick_loop, "SHIPPED_MODEL", tmp_path / "adqn.onnx")
    parser = argparse.ArgumentParser(prog="adqn")
    pick_loop.register(parser.add_subparsers())
    args = parser.parse_args(["pick-loop"])
    with caplog.at_level("INFO", logger="adqn.cli.pick_loop"):
        agent = pick_loop._agent(args)
        spec = agent.spec
    assert args.agent == "heuristic" and spec is None
    assert isinstance(agent, HeuristicAgent)
    warning = next(r for r in caplog.records if r.levelname == "WARNING")
    assert "HEURISTIC" in warning.getMessage() and "adqn.onnx" in warning.getMessage()
