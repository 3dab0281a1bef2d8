"""Recording a pick loop as it runs: the cycle folders, each cycle's Q maps and joint states, and run.rrd.

:func:`open_recording` puts the cell's arm behind a :class:`JointTap` (every executed trajectory kept on
the cell's clock) and returns a :class:`RunRecorder` for :class:`adqn.pickloop.PickLoop`: it writes what
:class:`adqn.pickloop.record.CycleRecorder` writes, adds ``q_maps.npz`` and ``joints.npz`` to each cycle
folder and, with rerun-sdk installed, logs each finished cycle into ``DIR/run.rrd``. Without rerun-sdk
the folder is complete all the same, and ``adqn view DIR`` converts it later.
"""

from __future__ import annotations

import json
import logging
from dataclasses import replace
from pathlib import Path

import numpy as np

from adqn.agents import Observation, RankedActions
from adqn.pickloop.record import CycleRecorder
from adqn.pickloop.timeline import CycleRecord
from adqn.recording.cycle_data import CycleData, JointSamples, RotationQ, chosen_rotation, save_extras
from adqn.recording.run_log import RunLog
from adqn.recording.sdk import INSTALL_HINT, RRD_NAME, ViewerUnavailableError
from hardware.cell import Cell
from hardware.interfaces import Arm, ArmWrapper, Clock
from hardware.types import JointTrajectory

logger = logging.getLogger(__name__)

JOINT_SAMPLE_PERIOD = 0.02  # s between the joint states kept of a trajectory (50 Hz: smooth plots)


class JointTap(ArmWrapper):
    """An Arm decorator that keeps the joint positions of every trajectory it executed, on ``clock``."""

    def __init__(self, arm: Arm, clock: Clock) -> None:
        super().__init__(arm)
        self.clock = clock
        self._times: list[np.ndarray] = []
        self._positions: list[np.ndarray] = []

    def execute(self, trajectory: JointTrajectory) -> None:
        """Run the trajectory on the wrapped arm; keep its samples, thinned, once it has run."""
        start = self.clock.now()
        self.inner.execute(trajectory)
        times = trajectory.times
        keep = np.unique(np.searchsorted(times, np.arange(0.0, times[-1], JOINT_SAMPLE_PERIOD)))
        keep = np.append(keep[keep < len(times) - 1], len(times) - 1)  # the end of the motion, always
        self._times.append(start + times[keep])
        self._positions.append(trajectory.positions[keep])

    def drain(self) -> JointSamples | None:
        """The joint positions since the last drain (None if the arm did not move)."""
        if not self._times:
            return None
        samples = JointSamples(np.concatenate(self._times), np.concatenate(self._positions))
        self._times, self._positions = [], []
        return samples


class RunRecorder:
    """The pick loop's recorder: cycle folders with Q maps and joint states, and ``run.rrd`` if it can.

    Args:
        root: the record folder.
        tap: the arm's joint tap (None: no joint states).
        log: the Rerun recording to log each cycle into (None: folders only).
    """

    def __init__(self, root: Path, *, tap: JointTap | None = None, log: RunLog | None = None) -> None:
        self.folders = CycleRecorder(root)
        self.tap = tap
        self.log = log
        self._observations: dict[int, Observation] = {}

    def observation(self, index: int, observation: Observation) -> None:
        """Save one cycle's frames and heightmaps (and keep them for the recording)."""
        self.folders.observation(index, observation)
        self._observations[index] = observation

    def cycle(self, cycle: CycleRecord, proposal: RankedActions | None) -> None:
        """Save one finished cycle, its Q maps and joint states; log it into the recording."""
        self.folders.cycle(cycle, proposal)
        folder = self.folders.folder(cycle.index)
        # The recording logs what the folder holds, so a converted folder shows the same.
        record = json.loads((folder / "cycle.json").read_text())
        q_maps = None
        if proposal is not None and proposal.q_maps is not None:
            k = chosen_rotation(record, proposal.q_maps.grasp_q)
            q_maps = RotationQ(k, proposal.q_maps.shift_q[k], proposal.q_maps.grasp_q[k])
        joints = None if self.tap is None else self.tap.drain()
        save_extras(folder, q_maps, joints)
        if self.log is not None:
            seen = self._observations.pop(cycle.index, None)
            frames, heightmaps = ([], None) if seen is None else (seen.frames, seen.heightmaps)
            self.log.log_cycle(CycleData(record, frames, heightmaps, q_maps, joints))

    def close(self) -> None:
        """Finish the recording (the ``.rrd`` is complete only after this)."""
        if self.log is not None:
            self.log.close()
            logger.info("recording: %s (open it with `adqn view %s`)", self.log.path, self.folders.root)


def open_recording(root: Path, cell: Cell, *, name: str) -> tuple[RunRecorder, Cell]:
    """A recorder for a pick loop into ``root`` and the cell to run it on (its arm behind a joint tap).

    Without rerun-sdk the recorder writes the folders alone and says once how to get ``run.rrd``.
    """
    root = Path(root)
    tap = JointTap(cell.arm, cell.clock)
    try:
        log: RunLog | None = RunLog(root / RRD_NAME, name=name)
    except ViewerUnavailableError:
        log = None
        logger.warning(
            "recording %s without %s: rerun-sdk is not installed (%s); `adqn view %s` converts it later",
            root,
            RRD_NAME,
            INSTALL_HINT,
            root,
        )
    return RunRecorder(root, tap=tap, log=log), replace(cell, arm=tap)
