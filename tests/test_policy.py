"""Action choice from Q maps: greedy, epsilon-greedy, ranking with NMS, grasp-only."""

from __future__ import annotations

import math

import numpy as np
import pytest
from numpy.typing import NDArray

from adqn.actions import Primitive, make_action
from adqn.perception.grid import HeightmapSpec
from adqn.policy import (
    QChoice,
    double_q_value,
    epsilon_greedy,
    greedy,
    object_masks,
    rank_actions,
    restrict_to_objects,
    state_value,
    to_action,
)

R = 16
SMALL = HeightmapSpec(x_min=0.40, x_max=0.46, y_min=-0.03, y_max=0.03)  # 30 x 30 pixels


def smooth_maps(shape: tuple[int, int, int], seed: int) -> tuple[NDArray[np.float32], NDArray[np.float32]]:
    """Q maps smooth in space and yaw, so the raw top cells would all be neighbours of one peak."""
    rng = np.random.default_rng(seed)
    rotations, rows, cols = np.meshgrid(*(np.arange(n) for n in shape), indexing="ij")
    maps = []
    for _ in range(2):
        q = np.zeros(shape)
        for _ in range(4):
            k0, r0, c0 = rng.uniform(0, shape[0]), rng.uniform(0, shape[1]), rng.uniform(0, shape[2])
            yaw = np.cos(2 * math.pi * (rotations - k0) / shape[0])
            q += rng.uniform(0.2, 1.0) * np.exp(-((rows - r0) ** 2 + (cols - c0) ** 2) / 60.0) * np.exp(yaw)
        maps.append((q + rng.normal(0, 1e-3, shape)).astype(np.float32))
    return maps[0], maps[1]


def yaw_steps(a: int, b: int, primitive: Primitive) -> int:
    period = R // 2 if primitive is Primitive.GRASP else R
    d = abs(a - b) % period
    return min(d, period - d)


def brute_force_nms(
    maps: dict[Primitive, NDArray[np.float32]], *, radius: float, yaw_window: int, top_k: int
) -> list[tuple[Primitive, int, int, int]]:
    cells = [(float(q[k, r, c]), p, k, r, c) for p, q in maps.items() for k, r, c in np.ndindex(q.shape)]
    cells.sort(key=lambda cell: -cell[0])
    kept: list[tuple[Primitive, int, int, int]] = []
    for _, p, k, r, c in cells:
        clash = any(
            p is kept_p
            and math.hypot(r - kept_r, c - kept_c) <= radius
            and yaw_steps(k, kept_k, p) < yaw_window
            for kept_p, kept_k, kept_r, kept_c in kept
        )
        if not clash:
            kept.append((p, k, r, c))
            if len(kept) == top_k:
                break
    return kept


def test_greedy_picks_the_global_max_across_both_maps() -> None:
    shift, grasp = smooth_maps((R, 30, 30), seed=0)
    grasp[5, 3, 7] = 10.0
    choice = greedy(shift, grasp)
    assert choice == QChoice(Primitive.GRASP, 5, 3, 7, 10.0)
    shift[11, 20, 2] = 11.0
    assert greedy(shift, grasp) == QChoice(Primitive.SHIFT, 11, 20, 2, 11.0)
    assert greedy(shift, grasp, primitives=[Primitive.GRASP]).primitive is Primitive.GRASP
    grasp[0, 0, 0] = 11.0  # an exact tie goes to the grasp
    assert greedy(shift, grasp).primitive is Primitive.GRASP


def test_epsilon_one_explores_only_occupied_pixels() -> None:
    shift, grasp = smooth_maps((R, 30, 30), seed=1)
    depth = np.zeros((30, 30), dtype=np.float32)
    depth[10:14, 18:25] = 0.04
    depth[2, 2] = 0.005  # below the object threshold: not "something there"
    rng = np.random.default_rng(0)
    choices = [epsilon_greedy(shift, grasp, depth, epsilon=1.0, rng=rng) for _ in range(400)]
    assert all(depth[c.row, c.col] > 0.01 for c in choices)
    assert {c.primitive for c in choices} == {Primitive.SHIFT, Primitive.GRASP}
    assert len({c.rotation for c in choices}) == R
    assert len({(c.row, c.col) for c in choices}) > 20
    assert all(c.explored for c in choices)  # the training log tells exploration from the greedy policy
    for c in choices[:20]:
        q_map = shift if c.primitive is Primitive.SHIFT else grasp
        assert c.q == pytest.approx(float(q_map[c.rotation, c.row, c.col]))
    empty = np.zeros_like(depth)
    anywhere = {epsilon_greedy(shift, grasp, empty, epsilon=1.0, rng=rng).row for _ in range(100)}
    assert len(anywhere) > 10
    assert epsilon_greedy(shift, grasp, depth, epsilon=0.0, rng=rng) == greedy(
        *restrict_to_objects(shift, grasp, depth)
    )
    assert not epsilon_greedy(shift, grasp, depth, epsilon=0.0, rng=rng).explored


def test_grasp_only_never_returns_a_shift() -> None:
    shift, grasp = smooth_maps((R, 30, 30), seed=2)
    shift += 5.0  # every shift beats every grasp
    only = [Primitive.GRASP]
    depth = np.full((30, 30), 0.03, dtype=np.float32)
    rng = np.random.default_rng(1)
    assert greedy(shift, grasp, primitives=only).primitive is Primitive.GRASP
    assert greedy(shift, grasp, primitives=["grasp"]).primitive is Primitive.GRASP
    for epsilon in (0.0, 0.5, 1.0):
        for _ in range(50):
            choice = epsilon_greedy(shift, grasp, depth, epsilon=epsilon, rng=rng, primitives=only)
            assert choice.primitive is Primitive.GRASP
    actions = rank_actions(shift, grasp, depth, SMALL, primitives=only)
    assert len(actions) == 10 and all(a.primitive is Primitive.GRASP for a in actions)
    assert rank_actions(shift, grasp, depth, SMALL)[0].primitive is Primitive.SHIFT


@pytest.mark.parametrize(("radius", "yaw_window"), [(4, 4), (6, 1), (3, 8)])
def test_nms_keeps_actions_apart_and_matches_brute_force(radius: int, yaw_window: int) -> None:
    shift, grasp = smooth_maps((R, 30, 30), seed=3)
    depth = np.zeros((30, 30), dtype=np.float32)
    actions = rank_actions(
        shift, grasp, depth, SMALL, top_k=10, nms_radius_px=radius, nms_yaw_steps=yaw_window
    )
    assert len(actions) == 10
    scores = [a.score for a in actions]
    assert scores == sorted(scores, reverse=True)
    first = greedy(shift, grasp)
    assert (actions[0].primitive, actions[0].rotation, actions[0].pixel) == (
        first.primitive,
        first.rotation,
        (first.row, first.col),
    )
    for i, a in enumerate(actions):
        for b in actions[i + 1 :]:
            if a.primitive is b.primitive:
                apart = math.hypot(a.row - b.row, a.col - b.col) > radius
                assert apart or yaw_steps(a.rotation, b.rotation, a.primitive) >= yaw_window
    expected = brute_force_nms(
        {Primitive.SHIFT: shift, Primitive.GRASP: grasp}, radius=radius, yaw_window=yaw_window, top_k=10
    )
    assert [(a.primitive, a.rotation, a.row, a.col) for a in actions] == expected


def test_without_suppression_the_ranking_is_the_plain_top_k() -> None:
    shift, grasp = smooth_maps((R, 30, 30), seed=4)
    depth = np.zeros((30, 30), dtype=np.float32)
    actions = rank_actions(shift, grasp, depth, SMALL, top_k=7, nms_radius_px=0, nms_yaw_steps=1)
    top = np.sort(np.concatenate([shift.ravel(), grasp.ravel()]))[::-1][:7]
    assert np.allclose([a.score for a in actions], top)
    # With suppression, neighbouring cells of one peak are no longer all of the top 10.
    spread = rank_actions(shift, grasp, depth, SMALL, nms_radius_px=5, nms_yaw_steps=4)
    plain = rank_actions(shift, grasp, depth, SMALL, nms_radius_px=0, nms_yaw_steps=1)
    assert len({a.pixel for a in spread}) > len({a.pixel for a in plain})


def test_grasps_half_a_turn_apart_are_one_grasp() -> None:
    shift = np.zeros((R, 30, 30), dtype=np.float32)
    grasp = np.zeros((R, 30, 30), dtype=np.float32)
    grasp[2, 10, 10] = grasp[10, 10, 10] = 5.0
    shift[2, 20, 20] = shift[10, 20, 20] = 4.0
    depth = np.zeros((30, 30), dtype=np.float32)
    actions = rank_actions(shift, grasp, depth, SMALL, top_k=3, nms_radius_px=0, nms_yaw_steps=1)
    assert [(a.primitive, a.rotation) for a in actions] == [
        (Primitive.GRASP, 2),
        (Primitive.SHIFT, 2),
        (Primitive.SHIFT, 10),
    ]


def test_min_score_and_exhaustion_end_the_ranking() -> None:
    shift, grasp = smooth_maps((R, 30, 30), seed=5)
    depth = np.zeros((30, 30), dtype=np.float32)
    threshold = float(np.quantile(grasp, 0.999))
    actions = rank_actions(shift, grasp, depth, SMALL, primitives=[Primitive.GRASP], min_score=threshold)
    assert 1 <= len(actions) < 10 and all(a.score >= threshold for a in actions)
    everything = rank_actions(shift, grasp, depth, SMALL, top_k=100, nms_radius_px=40, nms_yaw_steps=R)
    assert len(everything) == 2  # one per primitive covers the whole map


def test_actions_use_the_grid_and_the_surface_height() -> None:
    depth = np.zeros((30, 30), dtype=np.float32)
    depth[10:15, 11] = 0.05  # a thin wall; the grasp pixel is one column beside it
    grasp_choice = QChoice(Primitive.GRASP, 3, 12, 12, 0.7)
    grasp = to_action(grasp_choice, depth, SMALL, num_rotations=R)
    expected = make_action(
        Primitive.GRASP, row=12, col=12, rotation=3, surface_height=0.05, spec=SMALL, score=0.7
    )
    assert np.allclose(grasp.position, expected.position) and np.allclose(grasp.quat_xyzw, expected.quat_xyzw)
    assert np.allclose(grasp.position[:2], SMALL.pixel_to_base(12, 12)[:2])
    at_pixel = to_action(grasp_choice, depth, SMALL, num_rotations=R, grasp_window_px=0)
    assert at_pixel.position[2] < grasp.position[2]
    shift = to_action(QChoice(Primitive.SHIFT, 4, 12, 12, 0.1), depth, SMALL, num_rotations=R)
    assert shift.push is not None and np.allclose(shift.push, [0.0, 0.10, 0.0], atol=1e-12)


def test_bad_maps_are_refused() -> None:
    shift, grasp = smooth_maps((R, 30, 30), seed=6)
    depth = np.zeros((30, 30), dtype=np.float32)
    with pytest.raises(ValueError, match=r"\[R, H, W\]"):
        greedy(shift, grasp[:8])
    bad = grasp.copy()
    bad[0, 0, 0] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        greedy(shift, bad)
    with pytest.raises(ValueError, match="non-empty"):
        greedy(shift, grasp, primitives=[])
    with pytest.raises(ValueError, match="non-empty"):
        greedy(shift, grasp, primitives=["poke"])
    with pytest.raises(ValueError, match="epsilon"):
        epsilon_greedy(shift, grasp, depth, epsilon=1.5, rng=np.random.default_rng())
    with pytest.raises(ValueError, match="depth heightmap"):
        rank_actions(shift, grasp, depth[:20], SMALL)
    with pytest.raises(ValueError, match="nms_yaw_steps"):
        rank_actions(shift, grasp, depth, SMALL, nms_yaw_steps=0)


def test_actions_go_only_near_objects() -> None:
    shift, grasp = smooth_maps((R, 40, 40), seed=3)
    depth = np.zeros((40, 40), dtype=np.float32)
    depth[20:24, 20:24] = 0.05
    masks = object_masks(depth)
    assert masks[Primitive.GRASP][21, 21] and not masks[Primitive.GRASP][21, 30]
    assert not masks[Primitive.GRASP][21, 19]  # grasps go on the object, not beside it
    assert masks[Primitive.SHIFT][21, 30] and not masks[Primitive.SHIFT][2, 2]
    for action in rank_actions(
        shift, grasp, depth, HeightmapSpec(x_min=0.0, x_max=0.16, y_min=0.0, y_max=0.16, resolution=0.004)
    ):
        mask = masks[action.primitive]
        assert mask[action.row, action.col]
    # With nothing in view every cell stays allowed.
    assert all(m.all() for m in object_masks(np.zeros((40, 40), np.float32)).values())


def test_maps_restricted_once_give_the_same_choices_and_values() -> None:
    shift, grasp = smooth_maps((R, 40, 40), seed=4)
    target = smooth_maps((R, 40, 40), seed=5)
    depth = np.zeros((40, 40), dtype=np.float32)
    depth[5:9, 30:34] = 0.04
    allowed = restrict_to_objects(shift, grasp, depth)
    assert state_value(shift, grasp, depth, allowed=allowed) == state_value(shift, grasp, depth)
    assert double_q_value((shift, grasp), target, depth, allowed=allowed) == double_q_value(
        (shift, grasp), target, depth
    )
    rng = np.random.default_rng(0)
    assert epsilon_greedy(shift, grasp, depth, epsilon=0.0, rng=rng, allowed=allowed) == epsilon_greedy(
        shift, grasp, depth, epsilon=0.0, rng=rng
    )
    # The given maps are the ones read: with one cell left allowed, that cell is the choice.
    only = (np.full_like(allowed[0], -np.inf), np.full_like(allowed[1], -np.inf))
    only[1][3, 7, 31] = grasp[3, 7, 31]
    choice = epsilon_greedy(shift, grasp, depth, epsilon=0.0, rng=rng, allowed=only)
    assert (choice.primitive, choice.rotation, choice.row, choice.col) == (Primitive.GRASP, 3, 7, 31)
    assert state_value(shift, grasp, depth, allowed=only) == pytest.approx(float(grasp[3, 7, 31]))
