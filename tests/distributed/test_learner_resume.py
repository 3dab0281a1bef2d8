"""The learner killed with SIGKILL and resumed: nothing stored before its last checkpoint is lost."""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from types import ModuleType

import numpy as np
import pytest

from adqn.cli.main import main
from adqn.model.checkpoint import load_checkpoint
from adqn.rl.replay import TRANSITION_DTYPE, ReplayBuffer
from tests.distributed.conftest import read_log, set_flags
from tests.rl.conftest import tiny_overrides

pytestmark = pytest.mark.slow

OVERRIDES = tiny_overrides(checkpoint_every=5)


def _same_records(a: np.ndarray, b: np.ndarray) -> bool:
    """Structured transition records equal field by field (NaN equal to NaN)."""
    assert a.dtype == b.dtype == TRANSITION_DTYPE
    return len(a) == len(b) and all(
        np.array_equal(a[name], b[name], equal_nan=a[name].dtype.kind == "f")
        for name in TRANSITION_DTYPE.names or ()
    )


def _kill_once_past_a_checkpoint(run: Path, flags: list[str]) -> None:
    """Start ``adqn train --actors 2`` in its own session; SIGKILL the learner after its first checkpoint."""
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    cmd = [sys.executable, "-m", "adqn.cli.main", "train", "--out", str(run), "--actors", "2", *flags]
    proc = subprocess.Popen(cmd, env=env, start_new_session=True)
    checkpoint, log = run / "checkpoints" / "latest.pt", run / "log.jsonl"
    try:
        deadline = time.monotonic() + 400
        while time.monotonic() < deadline and proc.poll() is None:
            if checkpoint.exists() and log.exists() and len(read_log(log)) > 5:
                break
            time.sleep(0.2)
        assert proc.poll() is None, "the run ended before it could be killed"
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=30)
    finally:
        # The learner alone was killed; the local Ray it started (same session) is ended with it here.
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGKILL)


def test_a_killed_learner_resumes_with_every_transition_of_its_checkpoint(
    ray_cluster: ModuleType, tmp_path: Path
) -> None:
    run = tmp_path / "run"
    flags = ["--max-actions", "20", "--no-progress", *set_flags(OVERRIDES)]
    _kill_once_past_a_checkpoint(run, flags)
    saved = load_checkpoint(run / "checkpoints" / "latest.pt")
    stored = saved["state"]["actions"]
    assert stored >= 5 and stored % 5 == 0
    assert len(read_log(run / "log.jsonl")) > stored  # stored past the checkpoint, then lost with the kill
    capacity = OVERRIDES["replay_capacity"]
    # The replay's index is written just before the checkpoint: a kill between the two leaves it ahead.
    at_checkpoint = ReplayBuffer(run / "replay", capacity).records()[:stored]
    assert len(at_checkpoint) == stored

    assert main(["train", "--out", str(run), "--actors", "2", "--resume", *flags]) == 0

    replay = ReplayBuffer(run / "replay", capacity)
    after = replay.records()
    assert len(after) >= 20
    assert _same_records(after[:stored], at_checkpoint)
    # Their observations are all still there.
    assert len(replay.batch(replay.slots_oldest_first()[:stored]).indices) == stored
    assert [r["action"] for r in read_log(run / "log.jsonl")] == list(range(1, 21))
    ledger = load_checkpoint(run / "checkpoints" / "latest.pt")["distributed"]["ledger"]
    assert ledger["stored"] == 20
    assert ledger["acted"] == ledger["stored"] + sum(ledger["discarded"].values())
