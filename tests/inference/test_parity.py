"""The parity gate: variants are measured against fp32 on held-out observations and refused with numbers."""

from __future__ import annotations

import json
import shutil
import socket
from pathlib import Path

import numpy as np
import onnx
import pytest

from adqn.cli.main import main
from adqn.inference.export import synthetic_states
from adqn.inference.model_card import card_path, load_model_card, sha256_of
from adqn.inference.observations import (
    ObservationSet,
    load_observations,
    record_observations,
    save_observations,
)
from adqn.inference.parity import ParityError, check_at_start, enforce, measure_parity
from adqn.inference.predictor import Predictor
from adqn.inference.selection import check_backend, load_gated
from adqn.inference.variants import export_variant
from tests.inference import TINY_SPEC, tiny_model


def _held_out(count: int = 6) -> ObservationSet:
    states = synthetic_states(TINY_SPEC, count, seed=11)
    return ObservationSet(states, list(range(500, 500 + count)), {"split": "synthetic", "kinds": ["boxes"]})


def _calibration(count: int = 4) -> ObservationSet:
    return ObservationSet(
        synthetic_states(TINY_SPEC, count, seed=12), list(range(count)), {"split": "synthetic"}
    )


def _copy_model(tmp_path: Path, name: str) -> Path:
    out = tmp_path / f"{name}.onnx"
    shutil.copy(tiny_model(), out)
    shutil.copy(card_path(tiny_model()), card_path(out))
    return out


def _perturbed(tmp_path: Path) -> Path:
    """The tiny model with noise of its own size added to every weight: a broken variant."""
    out = _copy_model(tmp_path, "broken")
    model = onnx.load(str(out))
    rng = np.random.default_rng(0)
    for init in model.graph.initializer:
        values = onnx.numpy_helper.to_array(init)
        if values.dtype == np.float32 and values.size > 16:
            noisy = values + rng.normal(0.0, float(values.std()), values.shape).astype(np.float32)
            init.CopyFrom(onnx.numpy_helper.from_array(noisy, init.name))
    onnx.save(model, str(out))
    card = load_model_card(out).model_copy(update={"onnx_sha256": sha256_of(out), "precision": "fp16"})
    card.save(card_path(out))
    return out


def test_the_gate_refuses_a_broken_variant_with_its_numbers(tmp_path: Path) -> None:
    report = measure_parity(
        Predictor(_perturbed(tmp_path), threads=1),
        Predictor(tiny_model(), threads=1),
        _held_out(),
        reference_name="fp32",
        candidate_name="broken",
    )
    assert not report.passed and report.observations == 6
    with pytest.raises(
        ParityError, match=r"top-1 agreement \d+\.\d% \(needs >= 95%\), top-1 Q differs by up to"
    ):
        enforce(report, what="broken.onnx")


def test_the_same_model_passes_with_perfect_figures() -> None:
    model = Predictor(tiny_model(), threads=1)
    report = measure_parity(model, model, _held_out(3), reference_name="fp32", candidate_name="fp32")
    assert report.passed and report.top1_agreement == 1.0 and report.max_top1_q_diff == 0.0


def test_fp16_weights_pass_and_the_card_records_the_gate(tmp_path: Path) -> None:
    source = _copy_model(tmp_path, "tiny")
    card = export_variant(source, tmp_path / "tiny-fp16.onnx", precision="fp16", held_out=_held_out())
    out = tmp_path / "tiny-fp16.onnx"
    assert out.stat().st_size < 0.7 * source.stat().st_size  # half-size weights; the graph stays
    assert card.precision == "fp16" and card.source == load_model_card(source).model_id
    assert card.parity is not None and card.parity.passed and card.parity.observations == 6
    assert card.parity.top1_agreement >= 0.95 and card.parity.max_top1_q_diff <= 0.02
    assert "held-out" in card.parity.origin and "seeds 500-505" in card.parity.origin
    assert card.live_check is not None and (tmp_path / card.live_check.file).is_file()
    assert load_model_card(out) == card
    predictor, verdict = load_gated(out, "ort", threads=1)
    assert "parity gate passed" in verdict and predictor.card.precision == "fp16"


def test_a_failed_int8_variant_is_refused_and_nothing_is_written(tmp_path: Path) -> None:
    # A randomly initialised network has nearly flat Q maps, so int8 rounding moves its best action:
    # exactly what the gate is there to catch.
    source = _copy_model(tmp_path, "tiny")
    before = sorted(p.name for p in tmp_path.iterdir())
    with pytest.raises(ParityError, match=r"tiny-int8.onnx \(int8\) fails the parity gate on 6 observations"):
        export_variant(
            source,
            tmp_path / "tiny-int8.onnx",
            precision="int8",
            held_out=_held_out(),
            calibration=_calibration(),
        )
    assert sorted(p.name for p in tmp_path.iterdir()) == before


def test_calibration_and_held_out_must_not_share_seeds(tmp_path: Path) -> None:
    held = _held_out(2)
    with pytest.raises(ValueError, match="share seeds"):
        export_variant(
            _copy_model(tmp_path, "tiny"),
            tmp_path / "x-int8.onnx",
            precision="int8",
            held_out=held,
            calibration=held,
        )


def test_server_start_checks_the_card_gate_and_the_live_observations(tmp_path: Path) -> None:
    source = _copy_model(tmp_path, "tiny")
    out = tmp_path / "tiny-fp16.onnx"
    card = export_variant(source, out, precision="fp16", held_out=_held_out(4))
    predictor = Predictor(out, threads=1)
    assert check_at_start(predictor, card, out) is not None
    # A card whose recorded gate failed is refused, with its figures.
    assert card.parity is not None
    failed = card.model_copy(update={"parity": card.parity.model_copy(update={"passed": False})})
    with pytest.raises(ParityError, match="fails the parity gate on 4 observations"):
        check_at_start(predictor, failed, out)
    # Live-check answers that this model does not give are caught at start.
    assert card.live_check is not None
    live = tmp_path / card.live_check.file
    shipped = load_observations(live)
    for answer in shipped.meta["reference_top1"]:
        answer["q"] += 0.5
    save_observations(shipped, live)
    with pytest.raises(ParityError, match=r"live-check file .* missing or not the card's"):
        check_at_start(predictor, card, out)
    relisted = card.model_copy(
        update={"live_check": card.live_check.model_copy(update={"sha256": sha256_of(live)})}
    )
    with pytest.raises(ParityError, match=r"\(live check\) fails the parity gate"):
        check_at_start(predictor, relisted, out)


def test_serve_refuses_an_int8_variant_without_a_passed_gate(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    model = _copy_model(tmp_path, "tiny")
    variant = _copy_model(tmp_path, "tiny-int8")
    card = load_model_card(variant).model_copy(update={"precision": "int8"})
    card.save(card_path(variant))
    with pytest.raises(ParityError, match="no parity gate"):
        check_backend(model, "int8")
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    assert main(["serve", "--model", str(model), "--backend", "int8", "--port", str(port)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--backend int8" in err[0] and "no parity gate" in err[0]


def test_export_cli_writes_a_gated_fp16_variant(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    held = save_observations(_held_out(3), tmp_path / "held.npz")
    source = _copy_model(tmp_path, "tiny")
    out = tmp_path / "tiny-fp16.onnx"
    argv = ["export", str(source), "--precision", "fp16", "--held-out-data", str(held), "--out", str(out)]
    assert main(argv) == 0
    assert "top-1 agreement 100.0%" in capsys.readouterr().out
    assert json.loads(card_path(out).read_text())["parity"]["observations"] == 3
    assert main(["export", str(source), "--out", str(tmp_path / "again.onnx")]) == 2
    assert "is an ONNX model (fp32), not a training checkpoint" in capsys.readouterr().err


@pytest.mark.slow
def test_recorded_observations_are_training_split_scenes_and_round_trip(tmp_path: Path) -> None:
    recorded = record_observations(2, 7_000_000, "train", spec=TINY_SPEC, objects=3, purpose="test")
    assert recorded.seeds == [7_000_000, 7_000_001] and recorded.meta["split"] == "train"
    assert any(h.depth.max() > 0.01 for h in recorded.heightmaps)  # objects were seen
    loaded = load_observations(save_observations(recorded, tmp_path / "obs.npz"))
    assert loaded.seeds == recorded.seeds and loaded.meta["purpose"] == "test"
    for ours, theirs in zip(loaded.heightmaps, recorded.heightmaps, strict=True):
        assert np.array_equal(ours.depth, theirs.depth) and np.array_equal(ours.color, theirs.color)
        assert ours.spec == theirs.spec
    with pytest.raises(ValueError, match="at least one"):
        record_observations(0, 1, "train")
    with pytest.raises(ValueError, match="split must be"):
        record_observations(1, 1, "validation")
