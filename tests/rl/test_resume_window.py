"""A run killed between writing its replay and writing its checkpoint resumes without storing twice."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from adqn.rl.config import make_train_config
from adqn.rl.replay import ReplayBuffer
from adqn.rl.trainer import Trainer
from tests.rl.conftest import tiny_overrides
from tests.rl.test_same_outcomes import ScriptedEnv


def test_transitions_stored_after_the_checkpoint_are_dropped_on_resume(tmp_path: Path) -> None:
    config = make_train_config("cpu", "adqn", **tiny_overrides(seed=3, checkpoint_every=5, snapshot_every=0))
    run = tmp_path / "run"
    trainer = Trainer(config, run, ScriptedEnv(config.heightmap))
    trainer.run(5, progress=False)  # checkpoint at 5 actions
    at_checkpoint = ReplayBuffer(run / "replay", config.replay_capacity).records()
    checkpoint = run / "checkpoints" / "latest.pt"
    kept = checkpoint.read_bytes()
    trainer.run(8, progress=False)
    # What a kill between the replay's flush and the checkpoint leaves: the replay at 8, the checkpoint at 5.
    checkpoint.write_bytes(kept)
    assert len(ReplayBuffer(run / "replay", config.replay_capacity)) == 8

    resumed = Trainer(config, run, ScriptedEnv(config.heightmap), resume=True)
    assert resumed.state.actions == 5
    records = resumed.replay.records()
    assert records["step"].tolist() == at_checkpoint["step"].tolist() == list(range(5))
    for field in ("obs_id", "next_obs_id", "primitive", "rotation", "row", "col", "reward", "done"):
        assert records[field].tolist() == at_checkpoint[field].tolist(), field
    np.testing.assert_array_equal(records["next_max_q"], at_checkpoint["next_max_q"])
    resumed.run(8, progress=False)
    assert resumed.replay.records()["step"].tolist() == list(range(8))
