"""The served model's card decides what it ranks: a grasp-only model answers with grasps alone."""

from __future__ import annotations

from collections.abc import Iterator

import pytest
import torch

from adqn.client import GraspClient, GraspRequestError
from adqn.inference.export import export_checkpoint
from hardware.types import RGBDFrame
from server.app import create_app
from server.runner import BackgroundServer
from server.settings import ServerSettings
from tests.inference import write_checkpoint


@pytest.fixture(scope="module")
def grasp_only_server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[BackgroundServer]:
    root = tmp_path_factory.mktemp("grasp-only")
    checkpoint = write_checkpoint(root / "run" / "checkpoints" / "latest.pt")
    state = torch.load(checkpoint, weights_only=False)
    torch.save({**state, "method": "grasp-only"}, checkpoint)
    model = root / "grasp-only.onnx"
    card = export_checkpoint(checkpoint.parent.parent, model, verify_states=2)
    assert card.method == "grasp-only"
    with BackgroundServer(create_app(ServerSettings(model=model, threads=1))) as server:
        yield server


def test_a_grasp_only_model_ranks_grasps_by_default(
    grasp_only_server: BackgroundServer, scene: list[RGBDFrame]
) -> None:
    with GraspClient(grasp_only_server.base_url) as client:
        response = client.grasps(scene, top_k=10)
    assert response.actions and {a.primitive.value for a in response.actions} == {"grasp"}


def test_asking_a_grasp_only_model_for_shifts_is_refused_with_the_reason(
    grasp_only_server: BackgroundServer, scene: list[RGBDFrame]
) -> None:
    with GraspClient(grasp_only_server.base_url) as client, pytest.raises(GraspRequestError) as err:
        client.grasps(scene, primitives=("shift", "grasp"))
    assert "trained for grasp only" in str(err.value) and "cannot rank shift" in str(err.value)


def test_a_model_trained_for_both_ranks_both_by_default(
    server: BackgroundServer, scene: list[RGBDFrame]
) -> None:
    with GraspClient(server.base_url) as client:
        response = client.grasps(scene, top_k=20, min_score=-1e9)
    assert {a.primitive.value for a in response.actions} == {"shift", "grasp"}
