"""Rewards of the paper (Eq. 4-6) and of VPG, so evaluation can compare them.

Paper: a grasp earns 1 on success and 0 on failure; a shift earns ``1/dx - E(r)``, where dx is the distance
from the gripper centre to the nearest object centre after the push (Eq. 5) and E(r) the running mean of
1/dx over earlier shifts (Eq. 6).

1/dx is unbounded (dx -> 0 when the fingers end on an object's centre) and, in metres, of order 10-100,
which would drown the grasp reward of 1. So: dx is clamped below at ``dx_min`` (1 cm), the running mean is
taken of the clamped 1/dx, and the shift reward is clipped to [-shift_clip, +shift_clip] (default 0.5).
A shift can therefore never be worth more than half a successful grasp; its sign still says whether it
brought the gripper closer to an object than the shifts before it did. E(r) is the mean *before* this
shift (the expectation the new value is compared with) and is then updated with it.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from pydantic import BaseModel, ConfigDict, Field

RewardKind = Literal["paper", "vpg"]


class RewardConfig(BaseModel):
    """Reward options."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    kind: RewardKind = "paper"
    grasp_success: float = 1.0
    grasp_failure: float = 0.0
    dx_min: float = Field(0.01, gt=0.0, description="clamp of dx in Eq. 5 (m)")
    shift_clip: float = Field(0.5, gt=0.0, description="|shift reward| bound")
    vpg_shift_changed: float = 0.5
    # "distance": the paper's Eq. 5 (closer to an object than the shifts before). "enables-grasp": a shift
    # earns shift_enabled only if it moved something and more objects admit a grasp after it than before
    # (privileged sim geometry: adqn.sim.graspable), otherwise it costs shift_useless.
    shift_credit: Literal["distance", "enables-grasp"] = "distance"
    shift_enabled: float = 0.5
    shift_useless: float = -0.25


@dataclass
class ShiftExpectation:
    """The running mean E(r) of Eq. 6 over n shifts (kept in checkpoints)."""

    mean: float = 0.0
    count: int = 0

    def update(self, inverse_dx: float) -> None:
        """E_new = (1/n) * (1/dx) + ((n-1)/n) * E_old."""
        self.count += 1
        self.mean += (inverse_dx - self.mean) / self.count


class RewardModel:
    """Turns what a primitive did into a reward."""

    def __init__(self, config: RewardConfig, expectation: ShiftExpectation | None = None) -> None:
        self.config = config
        self.expectation = expectation or ShiftExpectation()

    def grasp(self, success: bool) -> float:
        """Eq. 4, first two cases (same for the VPG reward)."""
        return self.config.grasp_success if success else self.config.grasp_failure

    def enabling_shift(self, *, scene_changed: bool, graspable_before: int, graspable_after: int) -> float:
        """Reward of a shift under ``shift_credit="enables-grasp"``: did it make a grasp possible?"""
        enabled = scene_changed and graspable_after > graspable_before
        return self.config.shift_enabled if enabled else self.config.shift_useless

    def shift(self, *, dx: float | None, scene_changed: bool) -> float:
        """Reward of a shift.

        Args:
            dx: distance (m) from the gripper centre after the push to the nearest object centre, or None
                when no object is left (paper reward 0 then).
            scene_changed: whether the push moved anything (used by the VPG reward).

        Returns:
            The reward.
        """
        cfg = self.config
        if cfg.kind == "vpg":
            return cfg.vpg_shift_changed if scene_changed else 0.0
        if dx is None:
            return 0.0
        inverse_dx = 1.0 / max(dx, cfg.dx_min)
        # The first shift has no expectation to compare with: its reward is 0, not 1/dx.
        reward = 0.0 if self.expectation.count == 0 else inverse_dx - self.expectation.mean
        self.expectation.update(inverse_dx)
        return float(max(-cfg.shift_clip, min(cfg.shift_clip, reward)))
