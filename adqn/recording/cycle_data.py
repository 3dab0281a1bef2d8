"""What one recorded cycle holds for the viewer, live or read back from its folder.

A cycle folder of :class:`adqn.pickloop.record.CycleRecorder` has the frames, the heightmaps and
``cycle.json``; a run recorded with :mod:`adqn.recording.live` adds ``q_maps.npz`` (the Q maps of the
chosen rotation, when the agent computed them) and ``joints.npz`` (the joint positions the arm went
through, on the cell's clock). Folders written before have neither, and are viewed without them.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from adqn.perception.heightmap import Heightmaps
from adqn.pickloop.record import load_cycle
from hardware.types import RGBDFrame

Q_MAPS_FILE = "q_maps.npz"
JOINTS_FILE = "joints.npz"


@dataclass(frozen=True)
class RotationQ:
    """The shift and grasp Q maps [H, W] of one rotation (the chosen action's), on the heightmap grid."""

    rotation: int
    shift_q: NDArray[np.float32]
    grasp_q: NDArray[np.float32]


@dataclass(frozen=True)
class JointSamples:
    """Joint positions the arm went through: N sample times (s, the cell's clock) and N x dof positions."""

    times: NDArray[np.float64]
    positions: NDArray[np.float64]


@dataclass(frozen=True)
class CycleData:
    """One cycle as the viewer shows it.

    Attributes:
        record: the cycle's ``cycle.json`` (phases, outcome, executed and proposed actions).
        frames: the camera frames of its observation (none if it never observed).
        heightmaps: the heightmaps fused from them.
        q_maps: Q maps of the chosen rotation (None: a scripted or remote agent, or an older folder).
        joints: the arm's joint positions during the cycle (None: not recorded).
    """

    record: dict[str, Any]
    frames: list[RGBDFrame]
    heightmaps: Heightmaps | None
    q_maps: RotationQ | None = None
    joints: JointSamples | None = None

    @property
    def index(self) -> int:
        """The cycle's number."""
        return int(self.record["index"])


def save_extras(folder: Path, q_maps: RotationQ | None, joints: JointSamples | None) -> None:
    """Write ``q_maps.npz`` and ``joints.npz`` (whichever is given) into a cycle folder."""
    folder.mkdir(parents=True, exist_ok=True)
    if q_maps is not None:
        np.savez_compressed(
            folder / Q_MAPS_FILE,
            rotation=np.int64(q_maps.rotation),
            shift_q=q_maps.shift_q,
            grasp_q=q_maps.grasp_q,
        )
    if joints is not None:
        np.savez_compressed(folder / JOINTS_FILE, times=joints.times, positions=joints.positions)


def read_cycle_data(folder: Path) -> CycleData:
    """A cycle folder read back, with its Q maps and joint positions where they were saved.

    Raises:
        FileNotFoundError: if the folder holds no ``cycle.json``.
    """
    cycle = load_cycle(folder)
    q_maps = joints = None
    if (folder / Q_MAPS_FILE).is_file():
        with np.load(folder / Q_MAPS_FILE) as data:
            q_maps = RotationQ(int(data["rotation"]), data["shift_q"], data["grasp_q"])
    if (folder / JOINTS_FILE).is_file():
        with np.load(folder / JOINTS_FILE) as data:
            joints = JointSamples(data["times"], data["positions"])
    return CycleData(cycle.record, cycle.frames, cycle.heightmaps, q_maps, joints)


def chosen_rotation(record: dict[str, Any], grasp_q: NDArray[np.floating]) -> int:
    """The rotation whose maps a cycle shows: the executed action's, else the best proposal's, else the
    rotation holding the highest grasp Q."""
    action = record.get("action") or next(iter(record.get("proposed_actions") or []), None)
    if action is not None:
        return int(action["rotation"])
    return int(np.unravel_index(int(np.nanargmax(grasp_q)), grasp_q.shape)[0])
