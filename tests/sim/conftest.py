"""Shared fixtures: a headless PyBullet client with the table, and a simulated cell of the test split."""

from __future__ import annotations

from collections.abc import Iterator

import pybullet as p
import pytest

from adqn.perception.grid import HeightmapSpec
from adqn.sim.env import SimEnv
from hardware.config import CellConfig
from hardware.pybullet.furniture import add_table, connect_direct


@pytest.fixture
def client() -> Iterator[int]:
    """A DIRECT client with gravity and the table (top at z = 0); disconnected afterwards."""
    client_id = connect_direct()
    add_table(client_id)
    yield client_id
    p.disconnect(physicsClientId=client_id)


@pytest.fixture(scope="module")
def env() -> Iterator[SimEnv]:
    """The default cell over its whole workspace, drawing test-split objects; one per test module."""
    config = CellConfig()
    sim = SimEnv(config, HeightmapSpec.from_workspace(config.workspace), split="test")
    yield sim
    sim.close()
