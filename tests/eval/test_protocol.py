"""The test protocol on the real simulated cell: limits, lost objects, seeds, bad models refused early."""

from __future__ import annotations

import argparse
import hashlib
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from adqn.actions import Action, Primitive, make_action
from adqn.agents import AgentSpec, Observation, PredictorAgent, RankedActions
from adqn.cli import eval as eval_cli
from adqn.cli.main import UserError
from adqn.eval.cases import QUICK_CASES, CaseError, EvalCase, load_cases
from adqn.eval.metrics import compute_metrics
from adqn.eval.protocol import ProtocolConfig, evaluate, make_tasks, prepare_methods, run_episode
from adqn.inference.model_card import ModelCard, TensorInfo, sha256_of
from adqn.perception.grid import HeightmapSpec
from adqn.perception.heightmap import Heightmaps
from adqn.sim.env import SimEnv
from adqn.sim.objects import ObjectSpec
from adqn.sim.scene import Scene, SceneObject
from hardware.config import CellConfig

SPEC = HeightmapSpec()
EDGE_X = 0.78  # a box this close to the workspace's far edge is pushed off by a 0.10 m shift


@pytest.fixture(scope="module")
def env() -> Any:
    cell = SimEnv(CellConfig(), SPEC, split="test", carry_to_bin=True)
    yield cell
    cell.close()


def _edge_case(limit: int) -> EvalCase:
    box = ObjectSpec(kind="box", dimensions=(0.04, 0.04, 0.04), mass=0.05)
    obj = SceneObject(spec=box, position=(EDGE_X, 0.0, 0.02), quat_xyzw=(0.0, 0.0, 0.0, 1.0))
    return EvalCase("edge", Scene(name="edge", split="test", objects=(obj,)), 1, limit, "paper")


class ScriptedAgent:
    """Always proposes the same action: a fixed test input for the protocol loop."""

    name = "scripted"

    def __init__(self, action: Action) -> None:
        self.action = action

    def act(self, observation: Observation, *, top_k: int = 10) -> RankedActions:
        return RankedActions([self.action], 0.25)


def _action(primitive: Primitive, x: float, y: float) -> Action:
    row, col = SPEC.base_to_pixel(x, y)
    return make_action(primitive, row=row, col=col, rotation=0, surface_height=0.0, spec=SPEC)


def test_heuristic_two_cases_one_run(env: SimEnv) -> None:
    cases = load_cases(names=["case-10-adhesive", "case-11-stack"])
    config = ProtocolConfig(runs=1, strip_cases=1, strip_steps=2)
    outcomes = evaluate([AgentSpec("heuristic", "heuristic")], cases, config, workers=1, progress=False)
    assert [o.record.case for o in outcomes] == ["case-10-adhesive", "case-11-stack"]
    for outcome, case in zip(outcomes, cases, strict=True):
        r = outcome.record
        assert r.objects == case.objects == 3
        assert 1 <= len(r.actions) <= 2 * case.objects
        assert r.picks + r.objects_lost <= r.objects
        assert outcome.end in ("cleared", "workspace-empty", "action-limit", "no-action", "sim-error")
        assert len(outcome.steps) == len(r.actions)
        assert all(a.motion_time > 0 for a in r.actions)
    assert sum(o.record.picks for o in outcomes) >= 1
    assert 1 <= len(outcomes[0].frames) <= 2 and not outcomes[1].frames
    metrics = compute_metrics("heuristic", [o.record for o in outcomes])
    assert metrics.objects_total == 6


def test_pushed_out_object_is_counted_lost_not_hidden(env: SimEnv) -> None:
    agent = ScriptedAgent(_action(Primitive.SHIFT, EDGE_X - 0.05, 0.0))
    outcome = run_episode(env, agent, _edge_case(limit=2))
    assert outcome.record.objects_lost == 1
    assert outcome.record.picks == 0
    assert outcome.end == "workspace-empty"
    assert len(outcome.record.actions) == 1
    assert compute_metrics("scripted", [outcome.record]).success_rate == 0.0


def test_action_limit_and_vpg_failure_streak(env: SimEnv) -> None:
    miss = ScriptedAgent(_action(Primitive.GRASP, 0.45, -0.15))  # empty table far from the box
    limited = run_episode(env, miss, _edge_case(limit=1))
    assert (len(limited.record.actions), limited.end) == (1, "action-limit")
    assert [(a.success, a.inference_time) for a in limited.record.actions] == [(False, 0.25)]
    assert limited.steps[0].objects_left == 1
    # VPG's rule with a streak of 0: the first failure already ends the run, even with actions left.
    stalled = run_episode(env, miss, _edge_case(limit=9), failure_streak=0)
    assert (len(stalled.record.actions), stalled.end) == (1, "stalled")
    assert not stalled.record.vpg_completed()


def test_a_simulator_failure_ends_the_run_and_is_counted(env: SimEnv) -> None:
    # The cell refuses this action (jaws wider than the gripper) by raising ValueError, as it does when a
    # planned trajectory no longer starts at the arm's posture.
    too_wide = replace(_action(Primitive.GRASP, EDGE_X, 0.0), width=0.2)
    outcome = run_episode(env, ScriptedAgent(too_wide), _edge_case(limit=4), frames=1)
    assert outcome.end == "sim-error"
    assert outcome.error is not None and "grasp width" in outcome.error
    assert [a.success for a in outcome.record.actions] == [False]
    assert len(outcome.steps) == 1 and len(outcome.frames) == 1
    assert compute_metrics("scripted", [outcome.record]).actions == 1


def test_runs_differ_by_seed_and_methods_share_seeds() -> None:
    cases = load_cases(names=QUICK_CASES[:2])
    methods = [AgentSpec("random", "random"), AgentSpec("heuristic", "heuristic")]
    tasks = make_tasks(methods, cases, ProtocolConfig(runs=3, strip_cases=1), CellConfig())
    assert len(tasks) == 2 * 2 * 3
    seeds = {(t.method.name, t.case.name, t.run): t.seed for t in tasks}
    assert len({s for (m, _, _), s in seeds.items() if m == "random"}) == 6
    assert all(seeds[("random", c, k)] == seeds[("heuristic", c, k)] for _, c, k in seeds)
    kept = [(t.method.name, t.case.name) for t in tasks if t.keep_frames]
    assert kept == [("random", QUICK_CASES[0]), ("heuristic", QUICK_CASES[0])]


def _card_for(onnx: Path, spec: HeightmapSpec) -> None:
    """A model card beside ``onnx`` that is valid except, possibly, for its grid."""
    card = ModelCard(
        name="adqn-test",
        architecture={},
        preset="cpu",
        method="adqn",
        heightmap_spec=spec,
        channels={"color": ["r", "g", "b", "valid"], "depth": ["height"]},
        normalization={},
        num_rotations=16,
        padded_size=320,
        inputs=[TensorInfo(name="color", shape=["R", 4, 320, 320])],
        outputs=[TensorInfo(name="shift_q", shape=["R", 1, 320, 320])],
        opset=17,
        onnx_file=onnx.name,
        onnx_sha256=hashlib.sha256(onnx.read_bytes()).hexdigest(),
    )
    card.save(onnx.with_suffix(".json"))


def test_model_on_another_workspace_is_refused_before_any_run(tmp_path: Path) -> None:
    onnx = tmp_path / "shifted.onnx"
    onnx.write_bytes(b"not reached: the card is checked first")
    _card_for(onnx, HeightmapSpec(x_min=0.30, x_max=0.748))
    cases = load_cases(names=QUICK_CASES[:1])
    with pytest.raises(CaseError, match=r"model shifted .* was trained on heightmaps of x \[0.3, 0.748\]"):
        prepare_methods([AgentSpec("shifted", "model", model_path=onnx)], cases)
    with pytest.raises(FileNotFoundError, match="no ONNX model"):
        prepare_methods([AgentSpec("gone", "model", model_path=tmp_path / "gone.onnx")], cases)
    with pytest.raises(ValueError, match="unique"):
        prepare_methods([AgentSpec("random", "random"), AgentSpec("random", "random")], cases)


def _cli(*argv: str) -> argparse.Namespace:
    parser = argparse.ArgumentParser(prog="adqn")
    eval_cli.register(parser.add_subparsers(dest="command"))
    return parser.parse_args(["eval", *argv])


def test_cli_refuses_bad_input_before_running(tmp_path: Path) -> None:
    out = str(tmp_path / "out")
    with pytest.raises(UserError, match="nothing to evaluate"):
        eval_cli.run(_cli("--out", out))
    with pytest.raises(UserError, match="use random, heuristic, or NAME=PATH"):
        eval_cli.run(_cli("--method", "greedy", "--out", out))
    broken = tmp_path / "cases"
    broken.mkdir()
    (broken / "index.json").write_text("{ not json")
    with pytest.raises(CaseError, match=r"index.json: not valid JSON at line 1"):
        eval_cli.run(_cli("--method", "random", "--cases", str(broken), "--out", out))
    with pytest.raises(UserError, match="--vpg-only needs --vpg-cases"):
        eval_cli.run(_cli("--method", "random", "--vpg-only", "--out", out))
    assert not (tmp_path / "out").exists()
    specs = eval_cli.parse_methods(["heuristic", "vpg=models/vpg.onnx"], ["models/adqn.onnx"])
    assert [(s.name, s.kind, str(s.model_path)) for s in specs] == [
        ("heuristic", "heuristic", "None"),
        ("adqn", "model", "models/adqn.onnx"),
        ("vpg", "model", "models/vpg.onnx"),
    ]


def test_results_name_an_evaluated_model_file_by_its_sha256(tmp_path: Path) -> None:
    model = tmp_path / "m.onnx"
    model.write_bytes(b"not really a model, but a file with a hash")
    info = eval_cli.method_info(AgentSpec(name="m", kind="model", model_path=model))
    assert info == {"name": "m", "kind": "model", "model": str(model), "sha256": sha256_of(model)}
    assert eval_cli.method_info(AgentSpec(name="random", kind="random")) == {
        "name": "random",
        "kind": "random",
        "model": "",
    }


class _TablePredictor:
    """Implements the predictor interface PredictorAgent relies on, recording what it was asked."""

    spec = SPEC

    def __init__(self) -> None:
        self.asked: list[tuple[str, ...]] = []

    def predict_heightmaps(self, heightmaps: Heightmaps, **kwargs: Any) -> Any:
        self.asked.append(tuple(kwargs["primitives"]))
        time.sleep(0.01)
        actions = [_action(Primitive(p), 0.5, 0.0) for p in kwargs["primitives"]][: kwargs["top_k"]]
        q = np.zeros((16, *SPEC.shape), np.float32)  # the unrotated maps a predictor answers with
        return argparse.Namespace(actions=actions, timings={"inference": 0.01}, shift_q=q, grasp_q=q)


def test_predictor_agent_measures_inference_and_honours_primitives() -> None:
    rows, cols = SPEC.shape
    heightmaps = Heightmaps(
        color=np.zeros((rows, cols, 3), np.uint8),
        valid=np.ones((rows, cols), bool),
        depth=np.zeros((rows, cols), np.float32),
        spec=SPEC,
    )
    predictor = _TablePredictor()
    observation = Observation(frames=[], heightmaps=heightmaps)
    decision = PredictorAgent(predictor, primitives=("grasp",)).act(observation, top_k=3)
    assert decision.inference_time >= 0.01
    assert [a.primitive for a in decision.actions] == [Primitive.GRASP]
    dqn = PredictorAgent(predictor, random_primitive=True, seed=3)
    for _ in range(20):
        dqn.act(observation)
    assert {q for q in predictor.asked[1:]} == {("shift",), ("grasp",)}
