"""The one predictor: frames -> heightmaps -> Q maps -> ranked actions with poses, ONNX and torch alike."""

from __future__ import annotations

import json
import math
import shutil
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
import pytest

from adqn.actions import Primitive
from adqn.inference.export import synthetic_states
from adqn.inference.predictor import (
    EmptyWorkspaceError,
    ModelMismatchError,
    Predictor,
    TorchPredictor,
)
from adqn.perception.grid import HeightmapSpec
from adqn.perception.heightmap import Heightmaps
from hardware.transforms import make_transform, quat_to_matrix
from hardware.types import RGBDFrame
from tests.inference import TINY_SPEC, box_scene, oblique_pose, random_boxes, render_frame, tiny_model


@pytest.fixture(scope="module")
def predictor() -> Predictor:
    return Predictor(tiny_model(), threads=1)


@pytest.fixture(scope="module")
def torch_predictor() -> TorchPredictor:
    return TorchPredictor.from_checkpoint(tiny_model().parent.parent / "run")


def test_onnx_and_torch_predictors_agree_on_a_frame(
    predictor: Predictor, torch_predictor: TorchPredictor
) -> None:
    frames = box_scene(0)
    onnx_result = predictor.predict(frames, top_k=5)
    torch_result = torch_predictor.predict(frames, top_k=5)
    assert np.abs(onnx_result.grasp_q - torch_result.grasp_q).max() <= 1e-4
    assert np.abs(onnx_result.shift_q - torch_result.shift_q).max() <= 1e-4
    key = [(a.primitive, a.rotation, a.pixel) for a in onnx_result.actions]
    assert key == [(a.primitive, a.rotation, a.pixel) for a in torch_result.actions]


def test_prediction_contents(predictor: Predictor) -> None:
    result = predictor.predict(box_scene(1, views=2), top_k=6)
    rows, cols = TINY_SPEC.shape
    assert result.shift_q.shape == result.grasp_q.shape == (16, rows, cols)
    assert result.shift_q.dtype == np.float32
    assert result.heightmaps.spec == predictor.spec == TINY_SPEC
    assert result.heightmaps.depth.max() > 0.01  # the boxes are in the heightmap
    assert set(result.timings) == {"decode", "heightmap", "inference", "ranking"}
    assert result.timings["heightmap"] > 0 and result.timings["inference"] > 0
    assert 0 < len(result.actions) <= 6
    scores = [a.score for a in result.actions]
    assert scores == sorted(scores, reverse=True)


def test_action_poses(predictor: Predictor) -> None:
    heightmaps = synthetic_states(TINY_SPEC, 1, seed=2)[0]
    actions = predictor.predict_heightmaps(heightmaps, top_k=30).actions
    grasps = [a for a in actions if a.primitive is Primitive.GRASP]
    shifts = [a for a in actions if a.primitive is Primitive.SHIFT]
    assert grasps and shifts
    for action in actions:
        R = quat_to_matrix(action.quat_xyzw)
        assert np.allclose(R[:, 2], [0, 0, -1], atol=1e-9)  # top-down approach
        # The jaws' closing axis (TCP x) lies along the yaw, up to the half turn of a symmetric grasp.
        axis_yaw = math.atan2(R[1, 0], R[0, 0])
        assert math.isclose(math.remainder(axis_yaw - action.yaw, math.pi), 0.0, abs_tol=1e-9)
        assert math.isclose(action.yaw, action.rotation * 2 * math.pi / 16)
        x, y = TINY_SPEC.pixel_to_base(action.row, action.col)[:2]
        assert np.allclose(action.position[:2], [x, y])
    for grasp in grasps:
        assert grasp.width == pytest.approx(0.085) and grasp.push is None
        assert 0.0 < grasp.position[2] <= heightmaps.depth.max()
    for shift in shifts:
        assert shift.push is not None and np.linalg.norm(shift.push) == pytest.approx(0.10)
        assert np.allclose(shift.push[:2] / 0.10, [math.cos(shift.yaw), math.sin(shift.yaw)])
        assert np.allclose(shift.end_position, shift.position + shift.push)


def test_options_restrict_the_actions(predictor: Predictor) -> None:
    heightmaps = synthetic_states(TINY_SPEC, 1, seed=3)[0]
    everything = predictor.predict_heightmaps(heightmaps, top_k=20).actions
    grasps = predictor.predict_heightmaps(heightmaps, top_k=20, primitives=["grasp"]).actions
    assert grasps and all(a.primitive is Primitive.GRASP for a in grasps)
    threshold = float(np.median([a.score for a in everything]))
    strong = predictor.predict_heightmaps(heightmaps, top_k=20, min_score=threshold).actions
    assert strong and all(a.score >= threshold for a in strong) and len(strong) < len(everything)
    assert len(predictor.predict_heightmaps(heightmaps, top_k=2).actions) == 2
    with pytest.raises(ValueError, match="top_k"):
        predictor.predict_heightmaps(heightmaps, top_k=0)
    with pytest.raises(ValueError, match="unknown primitive"):
        predictor.predict_heightmaps(heightmaps, primitives=["poke"])
    with pytest.raises(ValueError, match="non-empty"):
        predictor.predict_heightmaps(heightmaps, primitives=[])


def test_one_session_serves_many_threads(predictor: Predictor) -> None:
    states = synthetic_states(TINY_SPEC, 4, seed=11)
    alone = [predictor.predict_heightmaps(s, top_k=3) for s in states]
    with ThreadPoolExecutor(max_workers=4) as pool:
        together = list(pool.map(lambda s: predictor.predict_heightmaps(s, top_k=3), states * 2))
    for expected, got in zip(alone * 2, together, strict=True):
        assert [a.to_dict() for a in got.actions] == [a.to_dict() for a in expected.actions]
        assert np.array_equal(got.grasp_q, expected.grasp_q)


def test_heightmaps_on_another_grid_are_refused(predictor: Predictor) -> None:
    other = HeightmapSpec(x_min=0.52, x_max=0.648, y_min=-0.064, y_max=0.064, resolution=0.002)
    rows, cols = other.shape
    heightmaps = Heightmaps(
        np.zeros((rows, cols, 3), np.uint8),
        np.ones((rows, cols), bool),
        np.zeros((rows, cols), np.float32),
        other,
    )
    with pytest.raises(ModelMismatchError, match=r"build heightmaps with Predictor\.spec"):
        predictor.predict_heightmaps(heightmaps)


def test_a_camera_that_misses_the_workspace_is_refused(predictor: Predictor) -> None:
    frame = render_frame(random_boxes(0), make_transform(oblique_pose()[:3, :3], [3.0, 3.0, 0.45]))
    with pytest.raises(EmptyWorkspaceError, match="sees a point inside the workspace"):
        predictor.predict([frame])
    blind = RGBDFrame(frame.color, np.zeros_like(frame.depth), frame.intrinsics, oblique_pose())
    with pytest.raises(EmptyWorkspaceError):
        predictor.predict([blind])


def test_a_model_that_does_not_match_its_card_is_refused(tmp_path: Path) -> None:
    model = tmp_path / "copy.onnx"
    shutil.copy(tiny_model(), model)
    with pytest.raises(FileNotFoundError, match="no model card"):
        Predictor(model)
    card = json.loads(tiny_model().with_suffix(".json").read_text())
    model.with_suffix(".json").write_text(json.dumps({**card, "onnx_sha256": "0" * 64}))
    with pytest.raises(ModelMismatchError, match="changed after export"):
        Predictor(model)
    model.with_suffix(".json").write_text(json.dumps({**card, "padded_size": 128}))
    with pytest.raises(ModelMismatchError, match="has shape"):
        Predictor(model)
    with pytest.raises(FileNotFoundError, match="export one with `adqn export`"):
        Predictor(tmp_path / "missing.onnx")
