"""The large-margin loss on demonstrated cells (adqn.rl.margin) and its place in the TD update."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
import torch

from adqn.actions import Primitive
from adqn.model.rotation import rotate_masks, rotated_pixel
from adqn.perception.heightmap import Heightmaps
from adqn.policy import object_masks
from adqn.rl.config import make_train_config
from adqn.rl.learner import QLearner
from adqn.rl.margin import large_margin_loss
from adqn.rl.replay import Batch
from tests.rl.conftest import tiny_overrides


def test_the_loss_is_zero_once_the_demonstrated_cell_leads_by_the_margin() -> None:
    maps = torch.zeros(1, 2, 4, 4)
    allowed = torch.ones(1, 2, 4, 4, dtype=torch.bool)
    maps[0, 0, 1, 2] = 1.0  # the demonstrated shift
    maps[0, 1, 3, 3] = 0.7  # the best grasp, 0.3 behind
    cell: dict[str, Any] = {"head": torch.tensor([0]), "row": torch.tensor([1]), "col": torch.tensor([2])}
    assert float(large_margin_loss(maps, allowed, margin=0.25, **cell)) == 0.0
    assert float(large_margin_loss(maps, allowed, margin=0.5, **cell)) == pytest.approx(0.2)
    # A rival the policy may not choose does not count.
    maps[0, 1, 0, 0] = 5.0
    allowed[0, 1, 0, 0] = False
    assert float(large_margin_loss(maps, allowed, margin=0.5, **cell)) == pytest.approx(0.2)


def test_cells_of_the_same_head_near_the_demonstrated_one_are_no_rivals() -> None:
    maps = torch.zeros(1, 2, 8, 8)
    maps[0, 0, 4, 4] = 1.0  # the demonstrated push
    maps[0, 0, 4, 5] = 1.2  # the push one cell over: the same push
    maps[0, 0, 0, 0] = 0.9  # a push far away
    cell: dict[str, Any] = {"head": torch.tensor([0]), "row": torch.tensor([4]), "col": torch.tensor([4])}
    allowed = torch.ones(1, 2, 8, 8, dtype=torch.bool)
    far_only = large_margin_loss(maps, allowed, margin=0.5, same_within_px=2.0, **cell)
    assert float(far_only) == pytest.approx(0.4)  # 0.9 + 0.5 - 1.0
    other_head_only = large_margin_loss(maps, allowed, margin=0.5, same_within_px=float("inf"), **cell)
    assert float(other_head_only) == 0.0  # the grasps, all 0, trail by 1.0


def test_the_gradient_raises_the_demonstrated_cell_and_lowers_the_best_rival() -> None:
    maps = torch.zeros(1, 2, 3, 3, requires_grad=True)
    with torch.no_grad():
        maps[0, 1, 2, 2] = 0.5
    loss = large_margin_loss(
        maps,
        torch.ones(1, 2, 3, 3, dtype=torch.bool),
        head=torch.tensor([0]),
        row=torch.tensor([0]),
        col=torch.tensor([0]),
        margin=0.5,
    )
    loss.backward()  # type: ignore[no-untyped-call]
    assert maps.grad is not None
    assert maps.grad[0, 0, 0, 0] < 0 and maps.grad[0, 1, 2, 2] > 0  # descent raises a_E, lowers the rival
    assert int((maps.grad != 0).sum()) == 2


@pytest.mark.parametrize("rotation", [0, 3, 4, 11])
def test_masks_land_where_rotated_pixel_puts_their_cells(rotation: int) -> None:
    mask = np.zeros((40, 40), bool)
    mask[5:9, 20:30] = True
    rotated = rotate_masks(torch.from_numpy(mask[None]), [rotation], num_rotations=16, padded_size=64)[0]
    assert rotated.shape == (64, 64)
    for row, col in [(6, 22), (7, 27), (30, 5)]:
        pixel = rotated_pixel(row, col, rotation, height=40, width=40, padded_size=64, num_rotations=16)
        assert bool(rotated[pixel.row, pixel.col]) == bool(mask[row, col])
    # Nearest sampling keeps the mask's area within the resampling's rounding.
    assert abs(int(rotated.sum()) - int(mask.sum())) <= 8


def _one_object_state(spec: object) -> Heightmaps:
    depth = np.zeros((64, 64), np.float32)
    depth[28:36, 24:40] = 0.05
    color = np.full((64, 64, 3), 120, np.uint8)
    return Heightmaps(color=color, valid=np.ones((64, 64), bool), depth=depth, spec=spec)  # type: ignore[arg-type]


def _shift_and_grasp(state: Heightmaps, *, demonstrated: bool) -> Batch:
    """A shift (demonstrated or not) that earned nothing and a grasp of the same object that succeeded."""
    return Batch(
        indices=np.array([0, 1]),
        color=np.stack([state.color] * 2),
        valid=np.stack([state.valid] * 2),
        depth=np.stack([state.depth] * 2),
        primitive=np.array([0, 1], np.int8),
        rotation=np.array([0, 0], np.int16),
        row=np.array([32, 32], np.int16),
        col=np.array([22, 32], np.int16),
        reward=np.array([0.0, 1.0], np.float32),
        next_max_q=np.array([0.0, 0.0], np.float32),
        done=np.array([True, True]),
        next_obs_id=np.array([-1, -1]),
        demonstrated=np.array([demonstrated, False]),
    )


def _lead_after_updates(*, margin: float, demonstrated: bool) -> float:
    """How far the shift leads every grasp of the scene at its rotation, after training."""
    config = make_train_config(
        "cpu",
        "adqn",
        **tiny_overrides(demonstrations={"fraction": 0.5, "margin": margin}, grasp_symmetry_labels=False),
    )
    learner = QLearner(config.network, config)
    state = _one_object_state(config.heightmap)
    batch = _shift_and_grasp(state, demonstrated=demonstrated)
    for _ in range(100):
        learner.update(batch, [state, state])
    q = learner.q_maps(state)
    grasps = q.grasp_q[0][object_masks(state.depth)[Primitive.GRASP]]
    return float(q.shift_q[0, 32, 22]) - float(grasps.max())


def test_a_demonstrated_shift_comes_to_lead_the_grasps_by_the_margin() -> None:
    # TD alone values the shift at 0 and the grasp at 1; the margin term reverses the choice.
    lead = _lead_after_updates(margin=0.5, demonstrated=True)
    assert lead > 0.3, f"the demonstrated shift leads by {lead:.3f}"


def test_the_margin_applies_to_demonstrated_transitions_only() -> None:
    lead = _lead_after_updates(margin=0.5, demonstrated=False)
    assert lead < -0.5, f"the shift nobody demonstrated leads by {lead:.3f}"


@pytest.mark.parametrize(
    ("method", "demonstrations", "fix"),
    [
        ("adqn", {"margin": 0.3}, "set a fraction above 0"),
        ("grasp-only", {"fraction": 0.5, "margin": 0.3}, "set margin_rivals 'all'"),
    ],
)
def test_a_margin_that_could_never_act_is_refused(
    method: str, demonstrations: dict[str, Any], fix: str
) -> None:
    with pytest.raises(ValueError, match=fix):
        make_train_config("fast", method, demonstrations=demonstrations)
