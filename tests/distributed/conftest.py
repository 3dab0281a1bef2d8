"""One local Ray for the package's tests (starting Ray costs seconds on 2 cores), shut down at the end."""

from __future__ import annotations

import json
from collections.abc import Iterator
from pathlib import Path
from types import ModuleType
from typing import Any

import pytest

from tests.rl.conftest import tiny_overrides


@pytest.fixture(scope="package")
def ray_cluster() -> Iterator[ModuleType]:
    """A local Ray sized to this machine, no dashboard; the CLI's Ray session uses it as it is."""
    import ray

    from adqn.distributed.engine import start_local

    start_local(ray)
    try:
        yield ray
    finally:
        ray.shutdown()


def set_flags(overrides: dict[str, Any]) -> list[str]:
    """``--set KEY=JSON`` flags for config overrides."""
    flags = []
    for key, value in overrides.items():
        flags += ["--set", f"{key}={json.dumps(value)}"]
    return flags


def tiny_flags() -> list[str]:
    """The tiny preset as ``adqn train`` flags."""
    return set_flags(tiny_overrides())


def read_log(path: Path) -> list[dict[str, Any]]:
    """The lines of a run's log.jsonl."""
    return [json.loads(line) for line in path.read_text().splitlines() if line.strip()]
