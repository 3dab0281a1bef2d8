"""Choosing actions from pixel-wise Q maps: greedy, epsilon-greedy and ranked top-k with NMS.

All functions take the Q maps already rotated back onto the heightmap grid: ``shift_q`` and ``grasp_q``
are [R, H, W] (R rotations, yaw_k = k * 2 pi / R) and ``depth`` the [H, W] heightmap in metres.
``primitives`` restricts the choice (e.g. grasp-only); it takes ``Primitive`` members or their names.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray

from adqn.actions import Action, Primitive, make_action
from adqn.perception.grid import HeightmapSpec
from adqn.perception.heightmap import OBJECT_HEIGHT

ALL_PRIMITIVES: tuple[Primitive, ...] = (Primitive.SHIFT, Primitive.GRASP)
# Where actions may go when an object is in view: a grasp on an object pixel, a shift within 10 px (2 cm)
# of one, since it starts beside what it pushes. A grasp on bare table can never succeed and a push
# through empty space changes nothing, so these cells are never chosen; this spares the learner thousands
# of pointless actions without biasing any choice among sensible ones. Grasps beside an object fail more
# often than on it: in a cpu training run that allowed 2 px (4 mm) around objects, grasps centred on
# table pixels succeeded 48 % of the time (119 grasps), on objects 68-75 % (471 grasps).
GRASP_MARGIN_PX = 0
SHIFT_MARGIN_PX = 10

AllowedMaps = tuple[NDArray[np.float64], NDArray[np.float64]]
"""(shift_q, grasp_q) as :func:`restrict_to_objects` returns them: cells an action may not use are -inf."""


def object_masks(depth: NDArray[np.floating]) -> dict[Primitive, NDArray[np.bool_]]:
    """Per primitive, the pixels an action may use: near an object, or everywhere if none is in view."""
    occupied = np.asarray(depth) > OBJECT_HEIGHT
    if not occupied.any():
        everywhere = np.ones(occupied.shape, dtype=bool)
        return {Primitive.GRASP: everywhere, Primitive.SHIFT: everywhere}
    # Distance (px) of every pixel to the nearest object pixel.
    distance = cv2.distanceTransform((~occupied).astype(np.uint8), cv2.DIST_L2, 5)
    return {Primitive.GRASP: distance <= GRASP_MARGIN_PX, Primitive.SHIFT: distance <= SHIFT_MARGIN_PX}


def restrict_to_objects(
    shift_q: NDArray[np.floating], grasp_q: NDArray[np.floating], depth: NDArray[np.floating]
) -> AllowedMaps:
    """Copies of the Q maps with cells outside :func:`object_masks` set to -inf."""
    masks = object_masks(depth)
    shift = np.where(masks[Primitive.SHIFT][None], shift_q, -np.inf)
    grasp = np.where(masks[Primitive.GRASP][None], grasp_q, -np.inf)
    return shift, grasp


def state_value(
    shift_q: NDArray[np.floating],
    grasp_q: NDArray[np.floating],
    depth: NDArray[np.floating],
    *,
    primitives: Sequence[Primitive | str] = ALL_PRIMITIVES,
    allowed: AllowedMaps | None = None,
) -> float:
    """max_a Q(s, a) over the actions the policy can take in s: the bootstrap value of Algorithm 1.

    Cells the policy never chooses (a grasp on bare table, a shift far from any object, the other head
    of a grasp-only learner) are never trained either, so their Q is whatever the network extrapolates;
    a max that included them would bootstrap from that noise and inflate every target.

    ``allowed``: these maps already restricted (:func:`restrict_to_objects`), where the caller has them.
    """
    return greedy(*_allowed(shift_q, grasp_q, depth, allowed), primitives=primitives).q


def double_q_value(
    online: tuple[NDArray[np.floating], NDArray[np.floating]],
    target: tuple[NDArray[np.floating], NDArray[np.floating]],
    depth: NDArray[np.floating],
    *,
    primitives: Sequence[Primitive | str] = ALL_PRIMITIVES,
    allowed: AllowedMaps | None = None,
) -> float:
    """Double DQN's bootstrap: the target net's Q at the online net's best action the policy can take.

    Args:
        online: the online net's (shift_q, grasp_q) maps of s'.
        target: the target net's (shift_q, grasp_q) maps of s'.
        depth: s' heightmap (which cells an action may use).
        primitives: the method's primitives.
        allowed: the online maps already restricted (:func:`restrict_to_objects`), where the caller has them.
    """
    best = greedy(*_allowed(*online, depth, allowed), primitives=primitives)
    shift_q, grasp_q = target
    maps = grasp_q if best.primitive is Primitive.GRASP else shift_q
    return float(maps[best.rotation, best.row, best.col])


def _allowed(
    shift_q: NDArray[np.floating],
    grasp_q: NDArray[np.floating],
    depth: NDArray[np.floating],
    allowed: AllowedMaps | None,
) -> AllowedMaps:
    """The caller's restricted maps, else these maps restricted; restricting the 16 rotations' maps is
    most of a choice's cost, so training does it once per observation."""
    return restrict_to_objects(shift_q, grasp_q, depth) if allowed is None else allowed


@dataclass(frozen=True)
class QChoice:
    """One cell of the Q maps: which primitive, rotation and pixel, and its Q value."""

    primitive: Primitive
    rotation: int
    row: int
    col: int
    q: float
    explored: bool = False  # drawn at random by epsilon-greedy (or demonstrated), not the greedy choice
    demonstrated: bool = False  # a privileged oracle's choice in training (adqn.rl.demonstrations)


def greedy(
    shift_q: NDArray[np.floating],
    grasp_q: NDArray[np.floating],
    *,
    primitives: Sequence[Primitive | str] = ALL_PRIMITIVES,
) -> QChoice:
    """The cell with the largest Q over the allowed maps (Algorithm 1: the larger max decides).

    On an exact tie between the two maps' maxima the grasp wins, since only a grasp can earn reward.

    Raises:
        ValueError: on mismatched or non-finite maps, or no allowed primitive.
    """
    return _best(_maps(shift_q, grasp_q, primitives))


def epsilon_greedy(
    shift_q: NDArray[np.floating],
    grasp_q: NDArray[np.floating],
    depth: NDArray[np.floating],
    *,
    epsilon: float,
    rng: np.random.Generator,
    primitives: Sequence[Primitive | str] = ALL_PRIMITIVES,
    allowed: AllowedMaps | None = None,
) -> QChoice:
    """Greedy with probability 1 - epsilon, otherwise a random allowed cell.

    The greedy choice is taken over the cells near an object (:func:`object_masks`; ``allowed``: these
    maps already restricted, where the caller has them). A random cell has a uniformly random allowed
    primitive, rotation and pixel; the pixel is drawn from those holding something
    (height > OBJECT_HEIGHT) when there are any, else from the whole map.

    Raises:
        ValueError: if epsilon is outside [0, 1], or on bad maps.
    """
    if not 0.0 <= epsilon <= 1.0:
        raise ValueError(f"epsilon must lie in [0, 1], got {epsilon}")
    maps = _maps(shift_q, grasp_q, primitives)
    heights = _depth(depth, shift_q.shape[1:])
    if rng.random() >= epsilon:
        return greedy(*_allowed(shift_q, grasp_q, heights, allowed), primitives=primitives)
    choosable = [p for p in ALL_PRIMITIVES if p in maps]
    primitive = choosable[int(rng.integers(len(choosable)))]
    rotation = int(rng.integers(shift_q.shape[0]))
    occupied = np.flatnonzero(heights > OBJECT_HEIGHT)
    pixel = int(rng.choice(occupied)) if occupied.size else int(rng.integers(heights.size))
    row, col = divmod(pixel, heights.shape[1])
    return QChoice(primitive, rotation, row, col, float(maps[primitive][rotation, row, col]), explored=True)


def to_action(
    choice: QChoice,
    depth: NDArray[np.floating],
    spec: HeightmapSpec,
    *,
    num_rotations: int,
    grasp_window_px: int = 2,
) -> Action:
    """The base-frame action of a Q-map cell.

    The surface height passed to ``make_action`` is the heightmap at the pixel for a shift, and for a
    grasp the highest value within ``grasp_window_px`` of it: a grasp centred a pixel off a thin object's
    edge then still aims below the object's top rather than at the table.
    """
    heights = _depth(depth, spec.shape)
    row, col = choice.row, choice.col
    if choice.primitive is Primitive.GRASP and grasp_window_px > 0:
        w = grasp_window_px
        surface = float(heights[max(row - w, 0) : row + w + 1, max(col - w, 0) : col + w + 1].max())
    else:
        surface = float(heights[row, col])
    return make_action(
        choice.primitive,
        row=row,
        col=col,
        rotation=choice.rotation,
        surface_height=surface,
        spec=spec,
        score=choice.q,
        num_rotations=num_rotations,
    )


def rank_actions(
    shift_q: NDArray[np.floating],
    grasp_q: NDArray[np.floating],
    depth: NDArray[np.floating],
    spec: HeightmapSpec,
    *,
    top_k: int = 10,
    nms_radius_px: int = 8,
    nms_yaw_steps: int = 4,
    primitives: Sequence[Primitive | str] = ALL_PRIMITIVES,
    min_score: float | None = None,
    grasp_window_px: int = 2,
) -> list[Action]:
    """The best actions, best first, with non-maximum suppression in x, y and yaw.

    Only cells near an object are ranked (:func:`object_masks`). Greedy NMS per primitive: once a cell
    is taken, every cell of the same primitive within
    ``nms_radius_px`` pixels (Euclidean) and fewer than ``nms_yaw_steps`` rotation steps is dropped.
    Yaw distance wraps around the full turn for shifts and around half a turn for grasps (a grasp at
    yaw and yaw + pi is the same grasp; both rotations stay in the maps, as in the paper). A shift and
    a grasp at one spot are different actions and do not suppress each other.

    Args:
        shift_q: [R, H, W] shift Q maps.
        grasp_q: [R, H, W] grasp Q maps.
        depth: [H, W] heightmap (m above the table).
        spec: the heightmap grid.
        top_k: at most this many actions.
        nms_radius_px: suppression radius (pixels); 0 suppresses only the same pixel.
        nms_yaw_steps: suppress rotations closer than this many steps; 1 only the same rotation.
        primitives: which primitives may be returned.
        min_score: drop actions whose Q is below this.
        grasp_window_px: see ``to_action``.

    Returns:
        Up to ``top_k`` actions, scores non-increasing.

    Raises:
        ValueError: on bad maps or NMS parameters.
    """
    _check_nms(top_k, nms_radius_px, nms_yaw_steps)
    num_rotations, height, width = np.shape(shift_q)
    _depth(depth, (height, width))
    _maps(shift_q, grasp_q, primitives)  # validates before masking turns cells to -inf
    shift_q, grasp_q = restrict_to_objects(shift_q, grasp_q, depth)
    maps = dict(_maps(shift_q, grasp_q, primitives))
    d_row, d_col = np.mgrid[-nms_radius_px : nms_radius_px + 1, -nms_radius_px : nms_radius_px + 1]
    disk = np.hypot(d_row, d_col) <= nms_radius_px
    actions: list[Action] = []
    while len(actions) < top_k:
        best = _best(maps)
        if not np.isfinite(best.q) or (min_score is not None and best.q < min_score):
            break
        actions.append(
            to_action(best, depth, spec, num_rotations=num_rotations, grasp_window_px=grasp_window_px)
        )
        _suppress(maps[best.primitive], best, disk, nms_yaw_steps=nms_yaw_steps)
    return actions


def _check_nms(top_k: int, nms_radius_px: int, nms_yaw_steps: int) -> None:
    if top_k < 1 or nms_radius_px < 0 or nms_yaw_steps < 1:
        raise ValueError(
            f"need top_k >= 1, nms_radius_px >= 0 and nms_yaw_steps >= 1; got {top_k}, {nms_radius_px}, "
            f"{nms_yaw_steps}"
        )


def _suppress(q: NDArray[np.floating], best: QChoice, disk: NDArray[np.bool_], *, nms_yaw_steps: int) -> None:
    """Set to -inf, in place, every cell of ``q`` (one primitive's [R, H, W] maps) that ``best`` suppresses:
    within the ``disk`` around its pixel and fewer than ``nms_yaw_steps`` rotation steps from its yaw
    (a grasp's yaw wrapping around half a turn)."""
    num_rotations, height, width = q.shape
    radius = disk.shape[0] // 2
    half_turn = best.primitive is Primitive.GRASP and num_rotations % 2 == 0
    period = num_rotations // 2 if half_turn else num_rotations
    steps = np.abs(np.arange(num_rotations) - best.rotation) % period
    near_yaw = np.flatnonzero(np.minimum(steps, period - steps) < nms_yaw_steps)
    top, left = best.row - radius, best.col - radius
    rows = slice(max(top, 0), min(best.row + radius + 1, height))
    cols = slice(max(left, 0), min(best.col + radius + 1, width))
    near = disk[rows.start - top : rows.stop - top, cols.start - left : cols.stop - left]
    for rotation in near_yaw:
        q[rotation, rows, cols][near] = -np.inf


def _best(maps: Mapping[Primitive, NDArray[np.floating]]) -> QChoice:
    best: QChoice | None = None
    # Grasp last, so it wins an exact tie.
    for primitive in sorted(maps, key=lambda p: p is Primitive.GRASP):
        q_map = maps[primitive]
        rotation, row, col = np.unravel_index(int(np.argmax(q_map)), q_map.shape)
        q = float(q_map[rotation, row, col])
        if best is None or q >= best.q:
            best = QChoice(primitive, int(rotation), int(row), int(col), q)
    assert best is not None
    return best


def _maps(
    shift_q: NDArray[np.floating], grasp_q: NDArray[np.floating], primitives: Sequence[Primitive | str]
) -> dict[Primitive, NDArray[np.floating]]:
    shift_q, grasp_q = np.asarray(shift_q), np.asarray(grasp_q)
    if shift_q.ndim != 3 or shift_q.shape != grasp_q.shape:
        raise ValueError(f"Q maps must both be [R, H, W], got {shift_q.shape} and {grasp_q.shape}")
    names = [p.value for p in ALL_PRIMITIVES]
    try:
        wanted = {Primitive(p) for p in primitives}
    except ValueError:
        raise ValueError(
            f"primitives must be a non-empty subset of {names}, got {list(primitives)}"
        ) from None
    if not wanted:
        raise ValueError(f"primitives must be a non-empty subset of {names}, got none")
    maps = {Primitive.SHIFT: shift_q, Primitive.GRASP: grasp_q}
    for primitive, q_map in maps.items():
        if primitive in wanted and np.isnan(q_map).any():
            raise ValueError(f"the {primitive.value} Q map holds NaN")
    return {p: m for p, m in maps.items() if p in wanted}


def _depth(depth: NDArray[np.floating], shape: tuple[int, ...]) -> NDArray[np.floating]:
    heights = np.asarray(depth)
    if heights.shape != tuple(shape):
        raise ValueError(f"the depth heightmap must be {tuple(shape)} like the Q maps, got {heights.shape}")
    return heights
