"""A cluster whose head goes away mid-run: the learner stops with a checkpoint and says how to resume."""

from __future__ import annotations

import contextlib
import os
import signal
import socket
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from adqn.model.checkpoint import load_checkpoint
from tests.distributed.conftest import read_log, tiny_flags

pytestmark = pytest.mark.slow


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _processes_of(marker: str) -> dict[int, str]:
    """Process ids and command lines of the processes whose command line holds ``marker``."""
    found = {}
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            with contextlib.suppress(OSError):
                cmdline = (entry / "cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
                if marker in cmdline:
                    found[int(entry.name)] = cmdline
    return found


@contextlib.contextmanager
def _ray_head() -> Iterator[tuple[str, str]]:
    """A Ray head started with `ray start` in its own temporary folder; (address, folder); ended after."""
    # Ray's socket paths must stay short: a folder of its own under the system's temporary folder.
    folder = tempfile.mkdtemp(prefix="adqn-ray-")
    port = _free_port()
    ray = Path(sys.executable).with_name("ray")
    env = {**os.environ, "OMP_NUM_THREADS": "1", "RAY_worker_niceness": "0"}
    head = [str(ray), "start", "--head", f"--port={port}", "--num-cpus=2", "--include-dashboard=false"]
    subprocess.run([*head, f"--temp-dir={folder}"], env=env, check=True, capture_output=True, timeout=120)
    try:
        yield f"127.0.0.1:{port}", folder
    finally:
        for pid in _processes_of(folder):  # the head's processes, started here
            with contextlib.suppress(ProcessLookupError):
                os.kill(pid, signal.SIGKILL)


def test_a_lost_cluster_stops_the_run_with_a_checkpoint_and_a_message(tmp_path: Path) -> None:
    run = tmp_path / "run"
    with _ray_head() as (address, folder):
        cmd = [sys.executable, "-m", "adqn.cli.main", "train", "--out", str(run), "--actors", "2"]
        cmd += ["--ray-address", address, "--max-actions", "500", "--no-progress", *tiny_flags()]
        proc = subprocess.Popen(
            cmd, env={**os.environ, "OMP_NUM_THREADS": "1"}, stderr=subprocess.PIPE, text=True
        )
        try:
            deadline = time.monotonic() + 400
            while time.monotonic() < deadline and proc.poll() is None:
                if (run / "log.jsonl").exists() and read_log(run / "log.jsonl"):
                    break
                time.sleep(0.5)
            assert proc.poll() is None, "the run ended before its cluster went away"
            heads = [pid for pid, line in _processes_of(folder).items() if "gcs_server" in line]
            assert len(heads) == 1
            os.kill(heads[0], signal.SIGKILL)  # the head's state store: the cluster is gone
            _, err = proc.communicate(timeout=120)
        finally:
            if proc.poll() is None:
                proc.kill()
    assert proc.returncode == 1
    assert "Ray cluster" in err and "continue it with --resume" in err
    # Everything stored before the loss is in the checkpoint.
    stored = len(read_log(run / "log.jsonl"))
    assert load_checkpoint(run / "checkpoints" / "latest.pt")["state"]["actions"] == stored > 0
