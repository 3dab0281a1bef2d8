"""ONNX export: the model card, the self-check against torch, and loud failure."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import onnx
import onnxruntime as ort
import pytest
import torch

from adqn.inference.export import ExportVerificationError, export_checkpoint, synthetic_states, verify_export
from adqn.inference.model_card import load_model_card, sha256_of
from adqn.inference.predictor import Predictor, TorchPredictor, load_checkpoint, resolve_checkpoint
from tests.inference import TINY_CONFIG, TINY_SPEC, tiny_model, write_checkpoint


def test_export_writes_a_verified_model_and_its_card() -> None:
    model = tiny_model()
    card = load_model_card(model)
    assert json.loads(model.with_suffix(".json").read_text())["onnx_sha256"] == sha256_of(model)
    assert card.name == "tiny" and card.onnx_file == "tiny.onnx"
    assert card.method == "adqn" and card.preset == "cpu"
    assert card.run == "tiny-test" and card.actions == 123 and card.train_command == "adqn train --preset cpu"
    assert card.heightmap_spec == TINY_SPEC
    assert card.architecture == TINY_CONFIG.model_dump()
    assert card.num_rotations == 16 and card.padded_size == TINY_CONFIG.input_size
    assert card.channels["color"] == ["red", "green", "blue", "valid"]
    assert card.normalization["depth"]["unit"] == "m above the table"
    assert card.evaluation is None
    check = card.export_check
    assert check is not None and check.states == 50 and check.top1_agreement == 1.0
    assert 0.0 <= check.max_abs_diff <= check.tolerance == 1e-4

    proto = onnx.load(str(model))
    assert max(op.version for op in proto.opset_import if op.domain in ("", "ai.onnx")) >= 17
    session = ort.InferenceSession(str(model), providers=["CPUExecutionProvider"])
    declared = {t.name: t.shape for t in [*card.inputs, *card.outputs]}
    actual = {t.name: t.shape for t in [*session.get_inputs(), *session.get_outputs()]}
    assert actual == declared


def test_onnx_matches_torch_on_fresh_states() -> None:
    checkpoint = load_checkpoint(tiny_model().parent.parent / "run")
    states = synthetic_states(TINY_SPEC, 3, seed=99)
    check = verify_export(
        Predictor(tiny_model(), threads=1),
        TorchPredictor(checkpoint.network, checkpoint.spec, config=checkpoint.config),
        states,
        tolerance=1e-4,
    )
    assert check.states == 3 and check.max_abs_diff <= 1e-4


def test_verification_catches_a_different_network() -> None:
    torch.manual_seed(7)
    from adqn.model.network import build_network

    other = TorchPredictor(build_network(TINY_CONFIG), TINY_SPEC, config=TINY_CONFIG)
    with pytest.raises(ExportVerificationError, match="state 0: ONNX and torch Q maps differ by"):
        verify_export(Predictor(tiny_model()), other, synthetic_states(TINY_SPEC, 2), tolerance=1e-4)


def test_failed_export_fails_loudly_and_leaves_nothing(tmp_path: Path) -> None:
    checkpoint = write_checkpoint(tmp_path / "model.pt", seed=3)
    out = tmp_path / "models" / "strict.onnx"
    # No float32 export reproduces torch to 1e-12 everywhere, so this check must fail.
    with pytest.raises(ExportVerificationError, match="more than 1e-12"):
        export_checkpoint(checkpoint, out, verify_states=2, tolerance=1e-12)
    assert not out.exists() and not out.with_suffix(".json").exists()


def test_export_records_given_states_and_evaluation(tmp_path: Path) -> None:
    checkpoint = write_checkpoint(tmp_path / "run" / "checkpoints" / "latest.pt", seed=4)
    states = synthetic_states(TINY_SPEC, 2, seed=5)
    card = export_checkpoint(
        checkpoint, tmp_path / "m.onnx", states=states, evaluation={"grasp_success": 0.5}
    )
    assert card.export_check is not None and card.export_check.states == 2
    assert load_model_card(tmp_path / "m.onnx").evaluation == {"grasp_success": 0.5}


def test_checkpoint_paths_and_bad_checkpoints(tmp_path: Path) -> None:
    run = tmp_path / "run"
    latest = write_checkpoint(run / "checkpoints" / "latest.pt")
    assert resolve_checkpoint(run) == latest and resolve_checkpoint(latest) == latest
    with pytest.raises(FileNotFoundError, match=r"without checkpoints/latest\.pt"):
        resolve_checkpoint(tmp_path)
    with pytest.raises(FileNotFoundError, match="no checkpoint at"):
        resolve_checkpoint(tmp_path / "nothing.pt")
    torch.save({"weights": {}}, tmp_path / "other.pt")
    with pytest.raises(ValueError, match="lacks model_state, model_config, heightmap_spec"):
        load_checkpoint(tmp_path / "other.pt")
    with pytest.raises(ValueError, match=r"must be a \.onnx file"):
        export_checkpoint(latest, tmp_path / "model.bin")


def test_synthetic_states_are_deterministic_boxes_on_a_table() -> None:
    first, again, other = (synthetic_states(TINY_SPEC, 4, seed=s) for s in (0, 0, 1))
    for a, b in zip(first, again, strict=True):
        assert np.array_equal(a.depth, b.depth) and np.array_equal(a.color, b.color)
    assert not all(np.array_equal(a.depth, b.depth) for a, b in zip(first, other, strict=True))
    for state in first:
        assert state.spec == TINY_SPEC and state.valid.all()
        assert (state.depth == 0).any() and (state.depth > 0.005).any()
        assert state.depth.max() <= TINY_SPEC.max_height


def test_the_card_records_only_an_evaluation_of_its_own_file(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from adqn.cli.main import main

    checkpoint = write_checkpoint(tmp_path / "run" / "checkpoints" / "latest.pt", seed=6)
    out = tmp_path / "models" / "m.onnx"
    assert main(["export", str(checkpoint), "--out", str(out), "--verify-states", "1"]) == 0
    sha = sha256_of(out)  # the export is deterministic: the same checkpoint gives the same file
    row = {"suite": "paper", "method": "m", "success_rate": 0.9, "picks_per_hour": 700.0}
    results = {
        "command_line": "adqn eval --model m=models/m.onnx --out runs/eval",
        "config": {"runs": 5},
        "wall_time_s": 12.0,
        "methods": [
            {"name": "heuristic", "kind": "heuristic"},
            {"name": "m", "kind": "model", "sha256": sha},
        ],
        "results": [{**row, "method": "heuristic"}, row],
    }
    evaluation = tmp_path / "results.json"
    evaluation.write_text(json.dumps(results))
    argv = [
        "export",
        str(checkpoint),
        "--out",
        str(out),
        "--verify-states",
        "1",
        "--evaluation",
        str(evaluation),
    ]
    assert main(argv) == 0
    card = load_model_card(out)
    assert card.onnx_sha256 == sha
    assert card.evaluation == {
        "command": results["command_line"],
        "runs_per_case": 5,
        "wall_time_s": 12.0,
        "results": [row],
    }

    results["methods"][1]["sha256"] = "0" * 64  # results of another file
    evaluation.write_text(json.dumps(results))
    capsys.readouterr()
    assert main(argv) == 2
    assert "holds no results for this model file" in capsys.readouterr().err
    assert out.is_file() and load_model_card(out).evaluation is None  # the export itself stands

    evaluation.write_text("{not json")
    assert main(argv) == 2
    assert "not a readable results.json" in capsys.readouterr().err
