"""The pick loop deciding through a real uvicorn grasp server, and stopping safely when it goes away."""

from __future__ import annotations

import json
from collections.abc import Iterator
from pathlib import Path

import pytest

from adqn.agents import RemoteAgent
from adqn.client import GraspClient
from adqn.inference.export import export_checkpoint
from adqn.pickloop import LoopConfig, Outcome, PickLoop, StopReason
from adqn.pickloop.outcome import LoopResult
from adqn.pickloop.record import SimJudge
from adqn.pickloop.report import build_report, write_report
from server.app import create_app
from server.runner import BackgroundServer
from server.settings import ServerSettings
from tests.inference import TINY_SPEC, write_checkpoint
from tests.pickloop import centre_scene, sim_env
from tests.pickloop.test_loop_sim import run_cli


@pytest.fixture(scope="module")
def model(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A randomly initialised network of the real architecture, exported to ONNX (checked on 2 states)."""
    root = tmp_path_factory.mktemp("model")
    checkpoint = write_checkpoint(root / "latest.pt")
    out = root / "tiny.onnx"
    export_checkpoint(checkpoint, out, verify_states=2)
    return out


@pytest.fixture
def server(model: Path) -> Iterator[BackgroundServer]:
    settings = ServerSettings(model=model, threads=1, workers=1, max_in_flight=2, warmup_runs=0)
    running = BackgroundServer(create_app(settings)).start()
    yield running
    running.stop()


def test_the_loop_runs_through_the_server_from_the_command_line(
    server: BackgroundServer, tmp_path: Path
) -> None:
    scene, report_path = tmp_path / "scene.json", tmp_path / "report.json"
    centre_scene(5, seed=3, path=scene)
    argv = ["--server", server.base_url, "--scene", str(scene), "--max-actions", "2", "--primitives", "grasp"]
    argv += [
        "--cameras",
        "overhead",
        "--retries",
        "1",
        "--backoff",
        "0.05",
        "--report",
        str(report_path),
        "--quiet",
    ]
    assert run_cli(argv) == 0
    report = json.loads(report_path.read_text())
    # A random model does not clear the scene; it must still complete its actions, reported consistently.
    assert report["stop_reason"] == "max_actions"
    assert report["counts"]["actions"] == 2
    assert report["decider"].startswith("server:")
    acted = [
        cycle for cycle in report["cycles"] if cycle["outcome"] in ("picked", "dropped", "missed", "shifted")
    ]
    assert len(acted) == 2
    for cycle in acted:
        assert cycle["action"]["primitive"] == "grasp"
        assert "server_inference" in cycle["decider_timings"]
        phases = [phase["name"] for phase in cycle["phases"]]
        observed = phases[phases.index("capture") :]  # after a retreat, when the arm was in view
        assert observed[:4] == ["capture", "perception", "inference", "check"]
    phase_sum = sum(phase["total_s"] for phase in report["phases"].values())
    assert phase_sum == pytest.approx(report["total_s"])
    grasps = report["counts"]["grasps"]
    assert report["grasp_success"] == pytest.approx(report["counts"]["picks"] / grasps)
    assert report["judge"]["objects"] == 5


def _run_until_the_server_goes(
    server: BackgroundServer, config: LoopConfig, *, judged: bool
) -> tuple[LoopResult, bool]:
    """A pick loop deciding through ``server``, which stops after the first cycle; the result and
    whether the jaws hold an object at the end (``judged``: the simulator judges each pick)."""
    client = GraspClient(server.base_url, timeout=5.0, retries=2, backoff=0.02)

    def stop_server_after_first_cycle(cycle: object, timeline: object) -> None:
        server.stop()

    try:
        with sim_env(scene=centre_scene(5, seed=3)) as env:
            decider = RemoteAgent(client, primitives=("grasp",), spec=TINY_SPEC)
            judge = SimJudge(env) if judged else None
            loop = PickLoop(env.cell, decider, config, judge=judge, on_cycle=stop_server_after_first_cycle)
            return loop.run(), env.cell.gripper.state().object_detected
    finally:
        client.close()


def test_a_server_that_goes_down_mid_run_stops_the_loop_safely(
    server: BackgroundServer, tmp_path: Path
) -> None:
    config = LoopConfig(cameras=("overhead",), max_actions=5, pipeline=False)
    result, holding = _run_until_the_server_goes(server, config, judged=True)
    assert result.stop_reason is StopReason.SERVER_UNAVAILABLE
    assert "after 3 attempt(s)" in result.stop_detail
    first, last = result.timeline.cycles
    assert first.acted
    assert last.outcome is Outcome.FAULT and [p.name for p in last.phases][-1] == "inference"
    assert not holding  # it stopped between motions, with the jaws empty
    report = json.loads(write_report(build_report(result), tmp_path / "report.json").read_text())
    assert report["stop_reason"] == "server_unavailable"
    assert report["counts"]["actions"] == 1


def test_pipelined_the_server_decides_the_next_pick_while_the_arm_carries(server: BackgroundServer) -> None:
    client = GraspClient(server.base_url, timeout=5.0, retries=1, backoff=0.02)
    try:
        with sim_env(scene=centre_scene(5, seed=3)) as env:
            decider = RemoteAgent(client, primitives=("grasp",), spec=TINY_SPEC)
            # Blended, every grasp (held or missed) rides on to the bin: each carry asks the server.
            config = LoopConfig(cameras=("overhead",), max_actions=3, pipeline=True, blend=True)
            result = PickLoop(env.cell, decider, config).run()
    finally:
        client.close()
    assert result.pipelining and result.stop_reason is StopReason.MAX_ACTIONS
    timeline = result.timeline
    prefetched = [
        cycle
        for cycle in timeline.cycles[1:]
        if cycle.phases[0].name == "capture"
        and cycle.phases[0].start is not None
        and cycle.phases[0].start < timeline.ends[cycle.index - 1]
    ]
    assert len(prefetched) >= 2  # observed and decided during the carry before it
    for cycle in prefetched:
        assert "server_inference" in cycle.timings
        # Asked by the worker right after that capture (placed where it ran, not after the release).
        capture, perception, inference = cycle.phases[:3]
        assert (perception.name, inference.name) == ("perception", "inference")
        assert perception.start == pytest.approx(float(capture.start or 0.0) + capture.duration)
        assert inference.start == pytest.approx(float(perception.start or 0.0) + perception.duration)


def test_pipelined_a_server_gone_mid_run_stops_the_loop_between_motions(server: BackgroundServer) -> None:
    config = LoopConfig(cameras=("overhead",), max_actions=5, pipeline=True, blend=True)
    result, holding = _run_until_the_server_goes(server, config, judged=False)
    # The decision for the second pick is asked for during the first carry: on a quiet machine it is back
    # before the carry ends and the server stops, and the one the second carry asks for finds the server
    # gone; on a loaded one the server may stop with it still in flight. Either way nothing is executed
    # without an answer decided before the server went, and the loop stops between motions, jaws empty.
    assert result.stop_reason is StopReason.SERVER_UNAVAILABLE
    assert result.timeline.cycles[-1].outcome is Outcome.FAULT
    assert 1 <= result.timeline.actions <= 2
    assert not holding
