"""Where a trained model comes from: the command that reproduces its run and the commit that trained it.

The command is rebuilt from the run's config rather than copied from the shell, so it names no local
path and holds every setting that differs from the preset (as ``--set`` overrides).
"""

from __future__ import annotations

import json
import subprocess
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import Any

from adqn.rl.config import TrainConfig, make_train_config

REPOSITORY = Path(__file__).resolve().parents[2]


def train_command(config: TrainConfig, run_name: str, max_actions: int) -> str:
    """The ``adqn train`` command that trains ``config`` into ``runs/RUN_NAME`` for ``max_actions``."""
    preset = make_train_config(config.preset, config.method).model_dump(mode="json")
    current = config.model_dump(mode="json")
    parts = ["adqn train", f"--preset {config.preset}", f"--method {config.method}"]
    parts += [f"--set {key}={json.dumps(value)}" for key, value in _differences(preset, current)]
    parts += [f"--out runs/{run_name}", f"--max-actions {max_actions}"]
    return " ".join(parts)


def _differences(
    base: Mapping[str, Any], other: Mapping[str, Any], prefix: str = ""
) -> Iterator[tuple[str, Any]]:
    for key, value in other.items():
        if isinstance(value, Mapping) and isinstance(base.get(key), Mapping):
            yield from _differences(base[key], value, f"{prefix}{key}.")
        elif base.get(key) != value:
            yield f"{prefix}{key}", value


def source_commit(repository: Path = REPOSITORY) -> str | None:
    """The checked-out commit of the code, with ``-dirty`` when tracked files differ; None outside git."""

    def git(*args: str) -> str:
        return subprocess.run(
            ["git", "-C", str(repository), *args], capture_output=True, text=True, check=True, timeout=10
        ).stdout.strip()

    try:
        commit = git("rev-parse", "HEAD")
        dirty = git("status", "--porcelain", "--untracked-files=no")
    except (OSError, subprocess.SubprocessError):
        return None
    return f"{commit}-dirty" if dirty else commit
