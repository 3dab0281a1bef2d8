"""Shared fixtures: a headless PyBullet client with the table."""

from __future__ import annotations

from collections.abc import Iterator

import pybullet as p
import pytest

from hardware.pybullet.furniture import add_table, connect_direct


@pytest.fixture
def client() -> Iterator[int]:
    """A DIRECT client with gravity and the table (top at z = 0); disconnected afterwards."""
    client_id = connect_direct()
    add_table(client_id)
    yield client_id
    p.disconnect(physicsClientId=client_id)
