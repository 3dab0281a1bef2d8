"""Training presets and impossible option combinations."""

from __future__ import annotations

import pytest

from adqn.rl.config import epsilon_at, make_train_config


def test_paper_preset_is_table_1() -> None:
    config = make_train_config("paper")
    assert config.learning_rate == 1e-4
    assert config.epsilon_start == 0.01 and config.epsilon_discount == 0.95
    assert config.gamma == 0.9
    assert config.replay_capacity == 500_000
    assert config.batch_size == 64
    assert config.max_episodes == 4000
    assert config.network.trunk_depth == 50 and config.network.fused_channels == 512


def test_the_cpu_preset_discounts_like_vpg_and_steps_faster_than_table_1() -> None:
    assert make_train_config("cpu").gamma == 0.5
    assert make_train_config("cpu").learning_rate == 1e-3


def test_methods_choose_attention_reward_and_primitives() -> None:
    assert make_train_config("cpu", "adqn").network.attention
    assert not make_train_config("cpu", "vpg").network.attention
    assert make_train_config("cpu", "vpg").reward.kind == "vpg"
    assert not make_train_config("cpu", "dqn").network.attention
    assert make_train_config("cpu", "grasp-only").primitives == ("grasp",)


def test_impossible_combinations_are_refused() -> None:
    with pytest.raises(ValueError, match="unknown preset"):
        make_train_config("gpu")
    with pytest.raises(ValueError, match="unknown method"):
        make_train_config("cpu", "ppo")
    with pytest.raises(ValueError, match="VPG reward"):
        make_train_config("cpu", "adqn", reward={"kind": "vpg"})
    with pytest.raises(ValueError, match="network expects"):
        make_train_config("cpu", "adqn", heightmap={"resolution": 0.004})


def test_epsilon_decays_per_episode_to_its_floor() -> None:
    config = make_train_config("paper")
    assert epsilon_at(config, 0) == pytest.approx(0.01)
    assert epsilon_at(config, 2) == pytest.approx(0.01 * 0.95**2)
    cpu = make_train_config("cpu")
    assert epsilon_at(cpu, 10_000) == cpu.epsilon_min
