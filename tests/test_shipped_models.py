"""The models shipped in models/: every card describes its own file, and the demo runs the ADQN model."""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest

from adqn import MODELS_DIR, SHIPPED_MODEL
from adqn.cli.main import main
from adqn.inference.model_card import load_model_card, sha256_of

SHIPPED = sorted(MODELS_DIR.glob("*.onnx"))
MAX_BYTES = 50 * 2**20


def test_the_adqn_model_is_shipped() -> None:
    assert SHIPPED_MODEL in SHIPPED, f"no {SHIPPED_MODEL.name} in {MODELS_DIR}: `make demo` needs it"


@pytest.mark.parametrize("model", SHIPPED, ids=lambda path: path.name)
def test_each_card_describes_its_own_file(model: Path) -> None:
    card = load_model_card(model)
    assert card.onnx_sha256 == sha256_of(model)
    assert model.stat().st_size < MAX_BYTES
    assert card.export_check is not None and card.export_check.top1_agreement == 1.0
    # Where the model comes from and how good it is.
    assert card.train_command is not None and card.train_command.startswith(
        f"adqn train --preset {card.preset}"
    )
    assert f"--method {card.method}" in card.train_command
    assert card.actions is not None and card.actions >= 1500
    assert card.commit is not None and re.fullmatch(r"[0-9a-f]{40}(-dirty)?", card.commit)
    assert card.evaluation is not None and card.evaluation["results"]
    assert all(row["method"] == card.evaluation["results"][0]["method"] for row in card.evaluation["results"])


@pytest.mark.slow
def test_the_demo_picks_with_the_shipped_model(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    report = tmp_path / "demo.json"
    assert main(["demo", "--objects", "3", "--max-actions", "4", "--report", str(report)]) == 0
    assert "the ADQN model" in capsys.readouterr().out
    result = json.loads(report.read_text())
    assert result["decider"].startswith("predictor:")
    assert result["counts"]["picks"] >= 1
