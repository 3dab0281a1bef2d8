"""Shared pytest options: ``--hardware`` runs the tests marked ``hardware`` against ``--cell``."""

from __future__ import annotations

import pytest
import torch

# Test models are tiny: one thread each avoids OpenMP oversubscription when tests share 2 cores with
# other processes (a multi-threaded tiny update can run 100x slower then).
torch.set_num_threads(1)


def pytest_addoption(parser: pytest.Parser) -> None:
    parser.addoption(
        "--hardware", action="store_true", default=False, help="run tests that need a physical cell"
    )
    parser.addoption("--cell", default=None, help="cell YAML (with a `real:` section) for the hardware tests")


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    if config.getoption("--hardware"):
        return
    skip = pytest.mark.skip(reason="needs a physical cell: run with --hardware --cell cell.yaml")
    for item in items:
        # Not `"hardware" in item.keywords`: keywords also hold folder names, and tests/hardware/ is one.
        if item.get_closest_marker("hardware") is not None:
            item.add_marker(skip)
