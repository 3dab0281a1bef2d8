"""The server's contract holds on every backend: served actions equal the in-process predictor's."""

from __future__ import annotations

from pathlib import Path

import pytest

from adqn import SHIPPED_MODEL
from adqn.client import GraspClient
from adqn.inference.backends import available_backends, variant_path
from adqn.inference.predictor import Predictor
from tests.inference import box_scene, tiny_model
from tests.server.conftest import serve

SHIPPED_INT8 = variant_path(Path(SHIPPED_MODEL), "int8")
CASES = [
    pytest.param(name, tiny_model, id=name)
    for name in available_backends()
    if name in ("ort", "openvino", "cuda")
]
# No int8 variant passes the parity gate yet (a random tiny network's Q maps are nearly flat, and static
# quantisation of the shipped model agrees on 59 % of top-1 actions): the server's int8 path is the refusal
# tested in tests/inference/test_parity.py. A gated variant beside a model joins this list by name.


@pytest.mark.parametrize(("backend", "model"), CASES)
def test_every_backend_serves_the_in_process_answer(backend: str, model: object) -> None:
    path = model()  # type: ignore[operator]
    expected = Predictor(path, threads=1, backend=backend)
    frames = box_scene(2)
    running = serve(model=path, backend=backend, workers=1)
    try:
        with GraspClient(running.base_url) as client:
            assert client.ready()
            response = client.grasps(frames, top_k=5)
            card = client.model_card()
    finally:
        running.stop()
    want = expected.predict(frames, top_k=5)
    assert [a.to_dict() for a in response.actions] == [a.to_dict() for a in want.actions]
    assert response.model_sha256 == expected.card.onnx_sha256 == expected.sha256
    assert card["onnx_sha256"] == expected.sha256 and card["precision"] == expected.card.precision
