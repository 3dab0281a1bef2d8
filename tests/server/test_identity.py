"""Every answer names the model that gave it; the client and the pick loop stop when it changes under them."""

from __future__ import annotations

from pathlib import Path

import httpx
import pytest

from adqn import __version__
from adqn.agents import RemoteAgent, ServerOptions
from adqn.agents.base import Observation
from adqn.client import GraspClient, ModelChangedError
from adqn.inference.export import export_checkpoint
from adqn.inference.predictor import Predictor
from adqn.perception.heightmap import make_heightmaps
from adqn.pickloop.cycle import decide
from adqn.pickloop.outcome import Stop, StopReason
from adqn.pickloop.timeline import CycleRecord
from hardware.types import RGBDFrame
from server.app import create_app
from server.runner import BackgroundServer
from server.settings import ServerSettings
from tests.inference import TINY_SPEC, tiny_model, write_checkpoint
from tests.server.conftest import grasp_request


@pytest.fixture(scope="module")
def other_model(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A second tiny model of other weights: another sha256."""
    root = tmp_path_factory.mktemp("other-model")
    checkpoint = write_checkpoint(root / "latest.pt", seed=1)
    out = root / "tiny.onnx"
    export_checkpoint(checkpoint, out, verify_states=2)
    return out


def _serve(model: Path, port: int = 0) -> BackgroundServer:
    settings = ServerSettings(model=model, threads=1, warmup_runs=0, retry_after_s=0)
    return BackgroundServer(create_app(settings), port=port).start()


def test_every_answer_carries_the_model_sha256_and_version(
    server: BackgroundServer, predictor: Predictor, scene: list[RGBDFrame]
) -> None:
    sha = predictor.card.onnx_sha256
    files, data = grasp_request(scene, top_k=1)
    with httpx.Client(base_url=server.base_url, timeout=30.0) as http:
        answers = [
            http.post("/v1/grasps", files=files, data=data),
            http.get("/v1/model"),
            http.get("/healthz"),
            http.get("/readyz"),
            http.get("/no-such-route"),
            http.post("/v1/grasps", json={}),  # 415
        ]
        for answer in answers:
            assert answer.headers["X-Model-Sha256"] == sha, answer.request.url
            assert answer.headers["X-Model-Id"] == predictor.card.model_id
            assert answer.headers["X-ADQN-Version"] == __version__
        body = answers[0].json()["model"]
        assert body == {"id": predictor.card.model_id, "sha256": sha, "version": __version__}


def test_the_client_stops_when_the_model_changed_under_it(other_model: Path, scene: list[RGBDFrame]) -> None:
    # Finding: a pick loop kept reporting the old model after the server was restarted with another one.
    first = _serve(tiny_model())
    port = first.port
    try:
        with GraspClient(first.base_url, retries=5, backoff=0.05) as client:
            old = client.grasps(scene, top_k=1).model_sha256
            assert client.model_sha256 == old
            first.stop()
            second = _serve(other_model, port=port)
            try:
                with pytest.raises(ModelChangedError, match="model changed") as raised:
                    client.grasps(scene, top_k=1)
                new = Predictor(other_model, threads=1).card.onnx_sha256
                assert old[:12] in str(raised.value) and new[:12] in str(raised.value)
                # And it stays stopped: a later answer of the new model is refused too.
                with pytest.raises(ModelChangedError):
                    client.model_card()
            finally:
                second.stop()
    finally:
        first.stop()


def test_the_pick_loop_stops_when_the_served_model_changed(other_model: Path, scene: list[RGBDFrame]) -> None:
    first = _serve(tiny_model())
    port = first.port
    options = ServerOptions(retries=5, backoff=0.05)
    agent = RemoteAgent.connect(first.base_url, options=options, primitives=("grasp",))
    observation = Observation(frames=scene, heightmaps=make_heightmaps(scene, TINY_SPEC))
    try:
        assert agent.act(observation, top_k=1).actions
        first.stop()
        second = _serve(other_model, port=port)
        try:
            stop = decide(agent, observation, CycleRecord(index=0), top_k=1)
        finally:
            second.stop()
    finally:
        agent.close()
        first.stop()
    assert isinstance(stop, Stop)
    assert stop.reason is StopReason.MODEL_CHANGED
    assert "model changed" in stop.detail and stop.is_fault
