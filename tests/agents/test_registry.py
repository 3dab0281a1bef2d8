"""One registry makes every agent from its spec; every agent answers one ``act(observation)``."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from adqn import SHIPPED_MODEL
from adqn.actions import Primitive
from adqn.agents import (
    AgentSpec,
    HeuristicAgent,
    Observation,
    PredictorAgent,
    RandomAgent,
    RankedActions,
    make_agent,
    model_available,
)
from adqn.perception.grid import HeightmapSpec
from adqn.perception.heightmap import Heightmaps


def _observation(spec: HeightmapSpec) -> Observation:
    """Two boxes on an empty table, as depth heightmaps (no frames: these agents read the heightmaps)."""
    rows, cols = spec.shape
    depth = np.zeros((rows, cols), np.float32)
    depth[40:61, 50:91] = 0.05  # the higher box, long along the columns
    depth[140:171, 120:131] = 0.03  # odd sizes: whole-pixel centroids
    heightmaps = Heightmaps(
        color=np.full((rows, cols, 3), 128, np.uint8),
        valid=np.ones((rows, cols), bool),
        depth=depth,
        spec=spec,
    )
    return Observation(frames=[], heightmaps=heightmaps)


def test_specs_parse_from_their_strings(tmp_path: Path) -> None:
    assert AgentSpec.parse("heuristic") == AgentSpec(name="heuristic", kind="heuristic")
    assert AgentSpec.parse("random", name="floor") == AgentSpec(name="floor", kind="random")
    server = AgentSpec.parse("http://127.0.0.1:8000", primitives=("grasp",))
    assert (server.kind, server.url, server.primitives) == ("server", "http://127.0.0.1:8000", ("grasp",))
    model = AgentSpec.parse(str(tmp_path / "m.onnx"))
    assert (model.kind, model.model_path) == ("model", tmp_path / "m.onnx")
    with pytest.raises(ValueError, match="agent spec"):
        AgentSpec.parse("")


def test_scripted_agents_rank_objects_and_report_their_time() -> None:
    observation = _observation(HeightmapSpec())
    heuristic = make_agent("heuristic")
    assert isinstance(heuristic, HeuristicAgent) and heuristic.spec is None
    ranked = heuristic.act(observation, top_k=5)
    assert isinstance(ranked, RankedActions)
    assert [(a.row, a.col) for a in ranked.actions] == [(50, 70), (155, 125)]  # highest first, centroids
    assert ranked.timings == {"inference": ranked.inference_time}
    first = make_agent(AgentSpec.parse("random"), seed=4).act(observation, top_k=6)
    again = make_agent("random", seed=4).act(observation, top_k=6)
    assert isinstance(make_agent("random"), RandomAgent)
    assert [(a.row, a.col, a.rotation) for a in first.actions] == [
        (a.row, a.col, a.rotation) for a in again.actions
    ]
    assert all(observation.heightmaps.depth[a.row, a.col] > 0 for a in first.actions)


@pytest.mark.skipif(not model_available(SHIPPED_MODEL), reason="the shipped model is not in this checkout")
def test_a_model_path_gives_the_model_in_process_on_its_grid() -> None:
    agent = make_agent(AgentSpec.parse(str(SHIPPED_MODEL), primitives=("grasp",)))
    assert isinstance(agent, PredictorAgent)
    assert agent.name.startswith("predictor:adqn@")
    assert agent.spec is not None
    ranked = agent.act(_observation(agent.spec), top_k=3)
    assert 1 <= len(ranked.actions) <= 3
    assert {a.primitive for a in ranked.actions} == {Primitive.GRASP}
    assert ranked.inference_time >= ranked.timings["inference"] > 0
    named = make_agent(
        AgentSpec(name="mine", kind="model", model_path=SHIPPED_MODEL, trained_method="grasp-only")
    )
    assert named.name == "mine" and isinstance(named, PredictorAgent) and named.primitives == ("grasp",)


def test_a_spec_without_its_target_is_refused() -> None:
    with pytest.raises(ValueError, match="no model path"):
        make_agent(AgentSpec(name="m", kind="model"))
    with pytest.raises(ValueError, match="no URL"):
        make_agent(AgentSpec(name="s", kind="server"))
