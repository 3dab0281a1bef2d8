"""Demonstrations: the privileged oracle stands in for epsilon-greedy in some training actions, and what is
stored is only the Q-map cell it chose."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from adqn.cli.main import main
from adqn.rl.config import DemonstrationConfig, make_train_config
from adqn.rl.demonstrations import Demonstrator, demonstrator_for
from tests.rl.conftest import TINY_MODEL, tiny_overrides

PACKED_ONLY = {
    "objects": 3,
    "max_actions": 6,
    "packed_weight": 1.0,
    "clutter_weight": 0.0,
    "adhesive_weight": 0.0,
    "stack_weight": 0.0,
}


def test_the_chance_of_a_demonstration_falls_to_zero_and_stays_in_its_scenes() -> None:
    config = DemonstrationConfig(fraction=0.5, until_actions=1000)
    assert [config.probability(n, "packed") for n in (0, 500, 1000, 4000)] == [0.5, 0.25, 0.0, 0.0]
    assert config.probability(0, "clutter") == 0.0
    assert DemonstrationConfig(fraction=0.3).probability(10**6, "packed") == 0.3


def test_no_demonstrator_unless_asked_and_none_outside_the_simulated_cell() -> None:
    assert demonstrator_for(make_train_config("cpu", "adqn"), env=object()) is None
    asked = make_train_config("cpu", "adqn", demonstrations={"fraction": 0.5})
    with pytest.raises(TypeError, match="simulated cell"):
        demonstrator_for(asked, env=object())


def test_a_network_of_other_rotations_is_refused() -> None:
    config = make_train_config(
        "cpu",
        "adqn",
        demonstrations={"fraction": 0.5},
        model=TINY_MODEL.model_copy(update={"num_rotations": 8}).model_dump(),
        heightmap={"resolution": 0.007},
    )
    with pytest.raises(ValueError, match="16 rotations"):
        Demonstrator(config, oracle=None)  # type: ignore[arg-type]


def _train(run: Path, method: str, fraction: float) -> list[dict[str, object]]:
    overrides = tiny_overrides(
        reward={"shift_credit": "enables-grasp"},
        episode=PACKED_ONLY,
        demonstrations={"fraction": fraction},
    )
    flags = [arg for key, value in overrides.items() for arg in ("--set", f"{key}={json.dumps(value)}")]
    argv = ["train", "--method", method, "--out", str(run), "--max-actions", "6", "--no-progress", *flags]
    assert main(argv) == 0
    return [json.loads(line) for line in (run / "log.jsonl").read_text().splitlines()]


@pytest.mark.slow
def test_demonstrated_pushes_free_grasps_in_packed_trays(tmp_path: Path) -> None:
    log = _train(tmp_path / "adqn", "adqn", 1.0)
    assert all(record["demonstrated"] and record["explored"] for record in log)
    shifts = [record for record in log if record["primitive"] == "shift"]
    grasps = [record for record in log if record["primitive"] == "grasp"]
    assert shifts, "the oracle shifts in a packed tray, where no wide box admits a grasp at first"
    assert all(record["reward"] == 0.5 for record in shifts)  # each one made a grasp possible
    assert sum(bool(record["success"]) for record in grasps) >= len(grasps) / 2
    # Grasp-only learns from the grasp oracle: demonstrations never give it a primitive it cannot take.
    grasp_only = _train(tmp_path / "grasp-only", "grasp-only", 1.0)
    assert {record["primitive"] for record in grasp_only} == {"grasp"}
    assert not any(record["demonstrated"] for record in _train(tmp_path / "none", "adqn", 0.0))
