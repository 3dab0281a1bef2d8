"""DQfD's large-margin loss on demonstrated actions (Hester et al., "Deep Q-learning from Demonstrations").

For a demonstrated cell a_E of state s the loss is ``max_a [Q(s, a) + l(a_E, a)] - Q(s, a_E)`` with
``l = margin`` everywhere but at a_E itself: it is zero once a_E's Q leads every rival by the margin. The
rivals are cells, at the executed rotation, that the policy could choose (:func:`adqn.policy.object_masks`,
carried into the rotated frame the network computed): the other head's (a demonstrated push against the
grasps of the same scene - the shift-or-grasp choice itself), and optionally the same head's beyond a
radius; all without a forward pass over the other 15 rotations.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import torch
from torch import Tensor

from adqn.actions import Primitive
from adqn.model.rotation import rotate_masks
from adqn.perception.heightmap import Heightmaps
from adqn.policy import object_masks


def choosable_cells(
    states: Sequence[Heightmaps],
    rotations: Sequence[int],
    *,
    primitives: Sequence[str],
    num_rotations: int,
    padded_size: int,
) -> Tensor:
    """Per entry, the rotated-frame cells [N, 2, S, S] (shift, grasp) the policy may choose.

    Args:
        states: each entry's observation.
        rotations: each entry's rotation index (the frame its Q maps are in).
        primitives: the method's primitives; a head outside them is never choosable.
        num_rotations: rotations per full turn.
        padded_size: S.
    """
    heads = []
    for primitive in (Primitive.SHIFT, Primitive.GRASP):
        if primitive.value in primitives:
            masks = np.stack([object_masks(state.depth)[primitive] for state in states])
            heads.append(
                rotate_masks(
                    torch.from_numpy(masks), rotations, num_rotations=num_rotations, padded_size=padded_size
                )
            )
        else:
            heads.append(torch.zeros(len(states), padded_size, padded_size, dtype=torch.bool))
    return torch.stack(heads, dim=1)


def large_margin_loss(
    maps: Tensor,
    allowed: Tensor,
    *,
    head: Tensor,
    row: Tensor,
    col: Tensor,
    margin: float,
    same_within_px: float = 0.0,
) -> Tensor:
    """The mean large-margin loss of demonstrated entries.

    Args:
        maps: [N, 2, S, S] Q maps (shift, grasp) in each entry's rotated frame, with gradients.
        allowed: [N, 2, S, S] bool, the cells the policy may choose (:func:`choosable_cells`).
        head: [N] the demonstrated head (0 shift, 1 grasp).
        row: [N] the demonstrated cell's row in the rotated frame.
        col: [N] its column.
        margin: l, the lead asked of the demonstrated cell.
        same_within_px: cells of the demonstrated head this close to it are the same action, not rivals:
            a convolutional map is smooth, and no network can make a push lead the push one pixel over.
    """
    idx = torch.arange(maps.shape[0])
    demonstrated = maps[idx, head, row, col]
    size = maps.shape[-1]
    rows = torch.arange(size).view(1, size, 1)
    cols = torch.arange(size).view(1, 1, size)
    near = (rows - row.view(-1, 1, 1)) ** 2 + (cols - col.view(-1, 1, 1)) ** 2 <= same_within_px**2
    rival = allowed.clone()
    rival[idx, head] &= ~near[idx]
    bonus = torch.full_like(maps, margin)
    bonus[idx, head, row, col] = 0.0
    rival[idx, head, row, col] = True  # the demonstrated cell itself competes at no bonus
    rivals = torch.where(rival, maps + bonus, torch.full_like(maps, -torch.inf))
    best = rivals.flatten(1).max(dim=1).values
    return (best - demonstrated).mean()
