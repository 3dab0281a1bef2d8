"""Rewards against hand-computed cases of the paper's Eq. 4-6 and of VPG."""

from __future__ import annotations

import pytest

from adqn.rl.reward import RewardConfig, RewardModel


def test_grasp_reward_is_one_or_zero() -> None:
    rewards = RewardModel(RewardConfig())
    assert rewards.grasp(True) == 1.0
    assert rewards.grasp(False) == 0.0


def test_shift_reward_follows_eq_4_to_6() -> None:
    rewards = RewardModel(RewardConfig(shift_clip=100.0))
    # First shift: no expectation yet -> 0; E becomes 1/0.1 = 10.
    assert rewards.shift(dx=0.1, scene_changed=True) == 0.0
    assert rewards.expectation.mean == pytest.approx(10.0)
    # Second: 1/0.05 - 10 = 10; E = (1/2) * 20 + (1/2) * 10 = 15.
    assert rewards.shift(dx=0.05, scene_changed=True) == pytest.approx(10.0)
    assert rewards.expectation.mean == pytest.approx(15.0)
    # Third: 1/0.2 - 15 = -10; E = (1/3) * 5 + (2/3) * 15 = 35/3.
    assert rewards.shift(dx=0.2, scene_changed=False) == pytest.approx(-10.0)
    assert rewards.expectation.mean == pytest.approx(35 / 3)


def test_shift_reward_is_clipped_and_dx_clamped() -> None:
    rewards = RewardModel(RewardConfig(shift_clip=0.5, dx_min=0.01))
    rewards.shift(dx=0.1, scene_changed=True)  # E = 10
    # dx = 0 would be infinite: clamped to 1 cm -> 100 - 10 = 90, clipped to 0.5.
    assert rewards.shift(dx=0.0, scene_changed=True) == 0.5
    assert rewards.expectation.mean == pytest.approx(55.0)
    assert rewards.shift(dx=1.0, scene_changed=True) == -0.5


def test_no_object_left_gives_zero_shift_reward() -> None:
    rewards = RewardModel(RewardConfig())
    assert rewards.shift(dx=None, scene_changed=True) == 0.0
    assert rewards.expectation.count == 0


def test_vpg_reward_pays_for_change_only() -> None:
    rewards = RewardModel(RewardConfig(kind="vpg"))
    assert rewards.shift(dx=0.01, scene_changed=True) == 0.5
    assert rewards.shift(dx=0.01, scene_changed=False) == 0.0
    assert rewards.grasp(True) == 1.0
