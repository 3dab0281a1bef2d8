"""The fast network (rotations on the features): work per frame, both forward paths, export, training."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pydantic
import pytest
import torch
import torch.nn.functional as F

from adqn.inference.export import export_checkpoint, synthetic_states, verify_export
from adqn.inference.predictor import Predictor, TorchPredictor, load_checkpoint
from adqn.model.config import ModelConfig, model_preset
from adqn.model.network import FeatureRotationNet, build_network, frame_flops
from adqn.model.rotation import rotate_inputs
from adqn.rl.config import make_train_config
from adqn.rl.learner import QLearner
from adqn.rl.replay import Batch
from tests.inference import TINY_CONFIG, TINY_SPEC, write_checkpoint

torch.set_num_threads(1)

TINY_FAST = TINY_CONFIG.model_copy(update={"rotate": "features"})


def test_the_fast_preset_does_at_least_eight_times_less_work_per_frame() -> None:
    cpu, fast = model_preset("cpu"), model_preset("fast")
    assert isinstance(build_network(fast), FeatureRotationNet)
    # Same trunks: only where the rotation happens differs.
    assert fast.model_copy(update={"rotate": "input"}) == cpu
    ratio = frame_flops(cpu) / frame_flops(fast)
    assert ratio >= 8.0, f"the fast preset does only {ratio:.1f}x less work per frame than cpu"


def test_all_rotations_and_single_pairs_give_the_same_maps() -> None:
    """forward (inference: every rotation of each state) and q_at (training: chosen pairs) agree."""
    torch.manual_seed(0)
    net = FeatureRotationNet(TINY_FAST).eval()
    size, rotations = TINY_FAST.input_size, TINY_FAST.num_rotations
    color, depth = torch.randn(2, 4, size, size), torch.randn(2, 1, size, size)
    with torch.no_grad():
        shift, grasp = net(color, depth)
        pairs_shift, pairs_grasp = net.q_at(
            color, depth, source=torch.tensor([1, 0, 1]), rotation=torch.tensor([3, 0, 15])
        )
    assert shift.shape == (2 * rotations, 1, size, size)
    rows = [1 * rotations + 3, 0, 1 * rotations + 15]
    torch.testing.assert_close(pairs_shift, shift[rows], rtol=1e-5, atol=1e-5)
    torch.testing.assert_close(pairs_grasp, grasp[rows], rtol=1e-5, atol=1e-5)
    # Different rotations of one state read different maps (the yaw reaches the heads).
    assert not torch.allclose(shift[0], shift[4])


def test_rotation_zero_leaves_the_features_in_place_and_others_turn_them_like_the_input() -> None:
    net = FeatureRotationNet(TINY_FAST)
    cells = TINY_FAST.feature_size
    features = torch.randn(1, 3, cells, cells)
    at_zero = F.grid_sample(features, net.grids[:1], mode="bilinear", align_corners=False)
    torch.testing.assert_close(at_zero, features)
    # A quarter turn of the feature grid is the input rotation's quarter turn at stride 16.
    quarter = TINY_FAST.num_rotations // 4
    turned = F.grid_sample(features, net.grids[quarter : quarter + 1], mode="nearest", align_corners=False)
    expected, _ = rotate_inputs(
        torch.cat([features[0], torch.zeros(1, cells, cells)]),
        torch.zeros(1, cells, cells),
        num_rotations=TINY_FAST.num_rotations,
        padded_size=cells,
        rotations=[quarter],
    )
    torch.testing.assert_close(turned[0], expected[0, :3])


def test_a_feature_grid_off_the_stride_is_refused_with_the_rule() -> None:
    with pytest.raises(pydantic.ValidationError, match="multiple of 32"):
        ModelConfig(heightmap_size=32, padded_size=48, rotate="features")


def test_exported_fast_model_takes_rotation_zero_and_matches_torch(tmp_path: Path) -> None:
    checkpoint = write_checkpoint(tmp_path / "run" / "checkpoints" / "latest.pt", config=TINY_FAST)
    out = tmp_path / "fast.onnx"
    card = export_checkpoint(checkpoint.parent.parent, out, verify_states=5)
    assert card.rotate == "features" and card.inputs[0].shape[0] == 1
    loaded = load_checkpoint(checkpoint)
    check = verify_export(
        Predictor(out, threads=1),
        TorchPredictor(loaded.network, loaded.spec, config=loaded.config),
        synthetic_states(TINY_SPEC, 3, seed=7),
        tolerance=1e-4,
    )
    assert check.states == 3 and check.max_abs_diff <= 1e-4


def test_a_td_update_trains_the_executed_rotation_of_the_fast_network() -> None:
    config = make_train_config(
        "cpu", "adqn", model=TINY_FAST.model_dump(), heightmap=TINY_SPEC.model_dump(), precision="fp32"
    )
    learner = QLearner(config.network, config)
    states = synthetic_states(TINY_SPEC, 2, seed=3)
    batch = Batch(
        indices=np.array([0, 1]),
        color=np.stack([s.color for s in states]),
        valid=np.stack([s.valid for s in states]),
        depth=np.stack([s.depth for s in states]),
        primitive=np.array([1, 0], dtype=np.int8),
        rotation=np.array([5, 12], dtype=np.int16),
        row=np.array([10, 20], dtype=np.int16),
        col=np.array([12, 8], dtype=np.int16),
        reward=np.array([1.0, 0.0], dtype=np.float32),
        next_max_q=np.array([0.0, 0.0], dtype=np.float32),
        done=np.array([True, True]),
        next_obs_id=np.array([-1, -1]),
        demonstrated=np.array([False, False]),
    )
    before = learner.executed_q(batch, states)
    maps = learner.q_maps(states[0])
    # The training path reads the same Q as the inference path at the executed (rotation, pixel).
    assert maps.grasp_q.shape == (TINY_FAST.num_rotations, *TINY_SPEC.shape)
    assert before[0] == pytest.approx(maps.grasp_q[5, 10, 12], abs=0.05)
    for _ in range(30):
        learner.update(batch, states)
    after = learner.executed_q(batch, states)
    assert abs(after[0] - 1.0) < abs(before[0] - 1.0) / 2
    assert abs(after[1]) < max(abs(before[1]) / 2, 0.05)
