"""ADQNNet: shapes of both presets, the no-attention baseline, ONNX export parity, bad input."""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
import onnxruntime as ort
import pydantic
import pytest
import torch

from adqn.model import (
    CBAM,
    INPUT_NAMES,
    MODEL_PRESETS,
    OUTPUT_NAMES,
    ADQNNet,
    ModelConfig,
    build_network,
    count_parameters,
    model_preset,
)

torch.set_num_threads(1)

TINY = ModelConfig(
    trunk_depth=18,
    trunk_width=8,
    trunk_channels=16,
    fused_channels=32,
    head_channels=8,
    heightmap_size=48,
    padded_size=64,
)


def randomise_batch_norm(net: torch.nn.Module, seed: int = 0) -> None:
    """Non-trivial running statistics, so eval-mode BN (and its export) is really exercised."""
    generator = torch.Generator().manual_seed(seed)
    for m in net.modules():
        if isinstance(m, torch.nn.BatchNorm2d):
            assert m.running_mean is not None and m.running_var is not None
            m.running_mean.copy_(torch.randn(m.num_features, generator=generator) * 0.1)
            m.running_var.copy_(torch.rand(m.num_features, generator=generator) + 0.5)
            m.weight.data.copy_(torch.rand(m.num_features, generator=generator) + 0.5)
            m.bias.data.copy_(torch.randn(m.num_features, generator=generator) * 0.1)


def inputs(batch: int, size: int, seed: int = 0) -> tuple[torch.Tensor, torch.Tensor]:
    generator = torch.Generator().manual_seed(seed)
    color = torch.randn(batch, 4, size, size, generator=generator)
    depth = torch.randn(batch, 1, size, size, generator=generator)
    return color, depth


@pytest.mark.parametrize(("preset", "size"), [("cpu", 224), ("cpu", 320), ("paper", 224)])
def test_preset_shapes(preset: str, size: int) -> None:
    net = build_network(model_preset(preset)).eval()
    print(f"{preset}: {count_parameters(net):,} parameters")
    color, depth = inputs(1, size)
    with torch.no_grad():
        features = net.features(color, depth)
        shift_q, grasp_q = net(color, depth)
    assert features.shape == (1, 512, size // 16, size // 16)
    assert shift_q.shape == grasp_q.shape == (1, 1, size, size)
    assert torch.isfinite(shift_q).all() and torch.isfinite(grasp_q).all()
    assert not torch.allclose(shift_q, grasp_q)


def test_presets_follow_the_design() -> None:
    cpu, paper = MODEL_PRESETS["cpu"], MODEL_PRESETS["paper"]
    assert (cpu.trunk_depth, cpu.trunk_channels, cpu.fused_channels) == (18, 256, 512)
    assert (paper.trunk_depth, paper.fused_channels) == (50, 512)
    for config in (cpu, paper):
        assert config.attention and config.num_rotations == 16
        assert (config.heightmap_size, config.padded_size, config.feature_size) == (224, 320, 20)
    with pytest.raises(KeyError, match="cpu"):
        model_preset("gpu")


def test_without_attention_is_a_plain_resnet() -> None:
    config = TINY.model_copy(update={"attention": False})
    plain = build_network(config).eval()
    assert not any(isinstance(m, CBAM) for m in plain.modules())
    attended = build_network(TINY)
    assert sum(isinstance(m, CBAM) for m in attended.modules()) == 2 * 8  # every block of two trunks
    assert count_parameters(plain) < count_parameters(attended)
    color, depth = inputs(2, 64)
    with torch.no_grad():
        shift_q, grasp_q = plain(color, depth)
    assert shift_q.shape == grasp_q.shape == (2, 1, 64, 64)


@pytest.mark.parametrize("depth", [34, 50])
def test_deeper_trunks_keep_stride_16(depth: int) -> None:
    config = TINY.model_copy(update={"trunk_depth": depth})
    net = build_network(config).eval()
    with torch.no_grad():
        assert net.features(*inputs(1, 64)).shape == (1, 32, 4, 4)


def test_onnx_export_matches_torch(tmp_path: Path) -> None:
    net = build_network(TINY).eval()
    randomise_batch_norm(net)
    path = tmp_path / "tiny.onnx"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        torch.onnx.export(
            net,
            inputs(2, 64),
            path,
            dynamo=False,
            opset_version=17,
            input_names=list(INPUT_NAMES),
            output_names=list(OUTPUT_NAMES),
            dynamic_axes={name: {0: "rotations"} for name in (*INPUT_NAMES, *OUTPUT_NAMES)},
        )
    session = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    assert [i.name for i in session.get_inputs()] == list(INPUT_NAMES)
    color, depth = inputs(3, 64, seed=1)  # a batch size other than the traced one
    onnx_shift, onnx_grasp = session.run(list(OUTPUT_NAMES), {"color": color.numpy(), "depth": depth.numpy()})
    with torch.no_grad():
        shift_q, grasp_q = net(color, depth)
    assert onnx_shift.shape == (3, 1, 64, 64)
    np.testing.assert_allclose(onnx_shift, shift_q.numpy(), atol=1e-4, rtol=0)
    np.testing.assert_allclose(onnx_grasp, grasp_q.numpy(), atol=1e-4, rtol=0)


def test_bad_inputs_are_refused() -> None:
    net = ADQNNet(TINY).eval()
    color, depth = inputs(2, 64)
    with pytest.raises(ValueError, match="colour input"):
        net(color[:, :3], depth)
    with pytest.raises(ValueError, match="disagree"):
        net(color, depth[:1])
    with pytest.raises(ValueError, match="multiples of 16"):
        net(color[..., :60, :60], depth[..., :60, :60])


def test_config_refuses_bad_values() -> None:
    with pytest.raises(pydantic.ValidationError, match="multiple of 16"):
        ModelConfig(padded_size=330)
    with pytest.raises(pydantic.ValidationError, match=">= heightmap_size"):
        ModelConfig(padded_size=208)
    with pytest.raises(pydantic.ValidationError, match="divide by 4"):
        ModelConfig(trunk_depth=50, trunk_channels=258)
    with pytest.raises(pydantic.ValidationError):
        ModelConfig(trunk_depth=101)  # type: ignore[arg-type]
    with pytest.raises(pydantic.ValidationError):
        ModelConfig(rotations=8)  # type: ignore[call-arg]
    assert ModelConfig(heightmap_size=48).padded_size == 96
