"""Training presets and impossible option combinations."""

from __future__ import annotations

import logging

import pytest

from adqn.cpu import CpuInfo
from adqn.rl.config import epsilon_at, make_train_config
from adqn.rl.learner import resolve_compute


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


XEON_AMX = CpuInfo(
    "Intel(R) Xeon(R) Platinum 8481C", frozenset({"avx2", "avx512f", "avx512_bf16", "amx_bf16"})
)
EPYC_AVX2 = CpuInfo("AMD EPYC", frozenset({"avx", "avx2", "fma", "f16c"}))


def test_auto_precision_follows_the_cpu(caplog: pytest.LogCaptureFixture) -> None:
    cpu_preset = make_train_config("cpu")
    assert cpu_preset.precision == "auto" and cpu_preset.channels_last == "auto"
    with caplog.at_level(logging.INFO, logger="adqn.rl.learner"):
        xeon = resolve_compute(cpu_preset, XEON_AMX)
        epyc = resolve_compute(cpu_preset, EPYC_AVX2)
    assert (xeon.precision, xeon.channels_last) == ("bf16", True)
    assert (epyc.precision, epyc.channels_last) == ("fp32", False)
    assert epyc.cpu == "AMD EPYC" and "emulated" in epyc.reason
    logged = [r.getMessage() for r in caplog.records]
    assert any(m.startswith("precision: fp32, channels_last: False (AMD EPYC: no amx_bf16") for m in logged)
    assert not [r for r in caplog.records if r.levelno >= logging.WARNING]
    # The paper preset is fp32 everywhere (a GPU preset; autocast here is CPU autocast).
    paper = make_train_config("paper")
    assert resolve_compute(paper, XEON_AMX).precision == "fp32"


def test_an_explicit_precision_wins_and_warns_without_native_bf16(caplog: pytest.LogCaptureFixture) -> None:
    bf16 = make_train_config("cpu", precision="bf16")
    with caplog.at_level(logging.INFO, logger="adqn.rl.learner"):
        assert resolve_compute(bf16, XEON_AMX).precision == "bf16"
        assert not [r for r in caplog.records if r.levelno >= logging.WARNING]
        forced = resolve_compute(bf16, EPYC_AVX2)
    assert forced.precision == "bf16" and forced.reason == "set in the config"
    warnings = [r.getMessage() for r in caplog.records if r.levelno == logging.WARNING]
    assert len(warnings) == 1 and "AMD EPYC lacks amx_bf16/avx512_bf16" in warnings[0]
    assert resolve_compute(make_train_config("cpu", precision="fp32"), XEON_AMX).precision == "fp32"
    # channels_last set explicitly is kept whatever the precision.
    nhwc = resolve_compute(make_train_config("cpu", channels_last=True), EPYC_AVX2)
    assert (nhwc.precision, nhwc.channels_last) == ("fp32", True)
    with pytest.raises(ValueError, match="precision"):
        make_train_config("cpu", precision="fp16")
