"""Disk-backed, compressed experience replay.

Observations (colour heightmap, valid mask, depth heightmap) are written once each as a compressed .npz
file; transitions are small fixed-size records in a ring of ``capacity`` slots that refer to them by id.
Memory therefore stays bounded by the index (about 40 bytes a slot) whatever the capacity, and the
buffer survives a restart: ``flush()`` writes the index atomically, ``ReplayBuffer(root)`` reopens it.
The buffer only stores and samples; it knows nothing of learning.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from adqn.perception.grid import HeightmapSpec
from adqn.perception.heightmap import Heightmaps

TRANSITION_DTYPE = np.dtype(
    [
        ("obs_id", np.int64),
        ("next_obs_id", np.int64),  # -1 while s' is unseen or for a terminal transition
        ("primitive", np.int8),  # 0 shift, 1 grasp
        ("rotation", np.int16),
        ("row", np.int16),
        ("col", np.int16),
        ("reward", np.float32),
        ("next_max_q", np.float32),  # max_a Q(s', a) when s' was first seen; NaN until then
        ("done", np.bool_),
        ("step", np.int64),  # the action counter when it was stored
        ("demonstrated", np.bool_),  # a privileged oracle chose it (adqn.rl.demonstrations)
    ]
)


@dataclass(frozen=True)
class StoredObservation:
    """What the replay keeps of an observation: its heightmap arrays (no frames, no grid; see
    :class:`adqn.agents.Observation` for what the cameras saw)."""

    color: NDArray[np.uint8]  # H x W x 3
    valid: NDArray[np.bool_]  # H x W
    depth: NDArray[np.float32]  # H x W, metres above the table

    @classmethod
    def of(cls, heightmaps: Heightmaps) -> StoredObservation:
        """What the replay stores of ``heightmaps``."""
        return cls(color=heightmaps.color, valid=heightmaps.valid, depth=heightmaps.depth)

    def heightmaps(self, spec: HeightmapSpec) -> Heightmaps:
        """The stored observation as heightmaps on the run's grid (what the network inputs are built from)."""
        return Heightmaps(color=self.color, valid=self.valid, depth=self.depth, spec=spec)


@dataclass(frozen=True)
class Batch:
    """A sampled mini-batch; arrays are stacked along the first axis."""

    indices: NDArray[np.int64]
    color: NDArray[np.uint8]
    valid: NDArray[np.bool_]
    depth: NDArray[np.float32]
    primitive: NDArray[np.int8]
    rotation: NDArray[np.int16]
    row: NDArray[np.int16]
    col: NDArray[np.int16]
    reward: NDArray[np.float32]
    next_max_q: NDArray[np.float32]
    done: NDArray[np.bool_]
    next_obs_id: NDArray[np.int64]  # -1 where s' is unseen or the transition is terminal
    demonstrated: NDArray[np.bool_]  # chosen by a privileged oracle, not by the network

    def states(self, spec: HeightmapSpec) -> list[Heightmaps]:
        """Each sample's observation s as heightmaps on the run's grid."""
        return [
            Heightmaps(color=self.color[i], valid=self.valid[i], depth=self.depth[i], spec=spec)
            for i in range(len(self.indices))
        ]


class ReplayBuffer:
    """Ring buffer of transitions over compressed observation files in ``root``."""

    def __init__(self, root: str | Path, capacity: int) -> None:
        if capacity < 1:
            raise ValueError(f"replay capacity must be at least 1, got {capacity}")
        self.root = Path(root)
        self.obs_dir = self.root / "obs"
        self.obs_dir.mkdir(parents=True, exist_ok=True)
        self.capacity = capacity
        self._slots = np.zeros(capacity, dtype=TRANSITION_DTYPE)
        self._size = 0
        self._head = 0  # next slot to write
        self._next_obs_id = 0
        if (self.root / "index.npy").exists():
            self._load()

    # -- observations ---------------------------------------------------------------------------
    def add_observation(self, obs: StoredObservation) -> int:
        """Store an observation; returns its id."""
        obs_id = self._next_obs_id
        self._next_obs_id += 1
        path = self._obs_path(obs_id)
        tmp = path.with_suffix(".tmp.npz")
        np.savez_compressed(tmp, color=obs.color, valid=obs.valid, depth=obs.depth.astype(np.float16))
        os.replace(tmp, path)
        return obs_id

    def observation(self, obs_id: int) -> StoredObservation:
        """Load a stored observation."""
        with np.load(self._obs_path(obs_id)) as data:
            return StoredObservation(
                color=data["color"], valid=data["valid"], depth=data["depth"].astype(np.float32)
            )

    # -- transitions ----------------------------------------------------------------------------
    def add(
        self,
        *,
        obs_id: int,
        primitive: int,
        rotation: int,
        row: int,
        col: int,
        reward: float,
        step: int,
        demonstrated: bool = False,
    ) -> int:
        """Store a transition whose s' is not seen yet; returns its slot."""
        slot = self._head
        record = (obs_id, -1, primitive, rotation, row, col, reward, np.nan, False, step, demonstrated)
        self._slots[slot] = record
        self._head = (self._head + 1) % self.capacity
        self._size = min(self._size + 1, self.capacity)
        self._drop_unreferenced()
        return slot

    def complete(self, slot: int, *, next_obs_id: int, next_max_q: float) -> None:
        """Record s' and max_a Q(s', a) for a stored transition."""
        self._slots[slot]["next_obs_id"] = next_obs_id
        self._slots[slot]["next_max_q"] = next_max_q

    def terminate(self, slot: int) -> None:
        """Mark a transition terminal: its target is the reward alone."""
        self._slots[slot]["done"] = True
        self._slots[slot]["next_max_q"] = 0.0

    def refresh(self, slots: NDArray[np.int64], next_max_q: NDArray[np.float32]) -> None:
        """Replace stored bootstrap values (e.g. recomputed by the target network)."""
        self._slots["next_max_q"][slots] = next_max_q

    def rewind(self, actions: int) -> int:
        """Drop the newest transitions stored at or after action ``actions``; how many were dropped.

        The trainer writes this index just before its checkpoint, so a run killed between the two
        resumes from a checkpoint older than its replay: the transitions of the actions it will act
        again must go, or the resumed run would store them twice. The newest kept transition keeps its
        s': the trainer checkpoints after observing, so that s' was already stored at the checkpoint.
        """
        dropped = 0
        while self._size > 0:
            last = (self._head - 1) % self.capacity
            if int(self._slots[last]["step"]) < actions:
                break
            self._slots[last] = np.zeros((), dtype=TRANSITION_DTYPE)
            self._head, self._size, dropped = last, self._size - 1, dropped + 1
        return dropped

    def __len__(self) -> int:
        return self._size

    def ready_slots(self) -> NDArray[np.int64]:
        """Slots whose target is known (s' seen or terminal)."""
        live = self._slots[: self._size]
        return np.flatnonzero(~np.isnan(live["next_max_q"]))

    def records(self) -> NDArray[np.void]:
        """The live transition records (a copy), oldest first."""
        return self._slots[self.slots_oldest_first()]

    def slots_oldest_first(self) -> NDArray[np.int64]:
        """The live slots in the order their transitions were stored."""
        if self._size < self.capacity:
            return np.arange(self._size, dtype=np.int64)
        return np.concatenate([np.arange(self._head, self.capacity), np.arange(self._head)]).astype(np.int64)

    def sample(self, batch_size: int, rng: np.random.Generator, *, balance: str = "uniform") -> Batch | None:
        """A random mini-batch of ready transitions, or None if there are none.

        Args:
            batch_size: transitions wanted (fewer if fewer are ready; never one twice).
            rng: the run's generator.
            balance: "uniform" (every ready transition alike) or "outcome" (each of grasp success, grasp
                failure, rewarded shift and other shift equally likely, whatever their counts).
        """
        ready = self.ready_slots()
        if len(ready) == 0:
            return None
        size = min(batch_size, len(ready))
        if balance == "uniform":
            return self.batch(rng.choice(ready, size=size, replace=False))
        if balance != "outcome":
            raise ValueError(f"replay balance must be 'uniform' or 'outcome', got {balance!r}")
        live = self._slots[ready]
        group = live["primitive"].astype(np.int64) * 2 + (live["reward"] > 0)
        weight = 1.0 / np.bincount(group, minlength=4)[group]
        return self.batch(rng.choice(ready, size=size, replace=False, p=weight / weight.sum()))

    def batch(self, slots: NDArray[np.int64]) -> Batch:
        """The transitions in ``slots`` with their observations, as a mini-batch."""
        rec = self._slots[slots]
        observations = [self.observation(int(i)) for i in rec["obs_id"]]
        return Batch(
            indices=slots.astype(np.int64),
            color=np.stack([o.color for o in observations]),
            valid=np.stack([o.valid for o in observations]),
            depth=np.stack([o.depth for o in observations]),
            primitive=rec["primitive"].copy(),
            rotation=rec["rotation"].copy(),
            row=rec["row"].copy(),
            col=rec["col"].copy(),
            reward=rec["reward"].copy(),
            next_max_q=rec["next_max_q"].copy(),
            done=rec["done"].copy(),
            next_obs_id=rec["next_obs_id"].copy(),
            demonstrated=rec["demonstrated"].copy(),
        )

    # -- persistence ----------------------------------------------------------------------------
    def flush(self) -> None:
        """Write the index atomically (observation files are already on disk)."""
        tmp = self.root / "index.tmp.npy"
        np.save(tmp, self._slots)
        os.replace(tmp, self.root / "index.npy")
        meta = {
            "capacity": self.capacity,
            "size": self._size,
            "head": self._head,
            "next_obs_id": self._next_obs_id,
        }
        tmp_meta = self.root / "meta.tmp.json"
        tmp_meta.write_text(json.dumps(meta))
        os.replace(tmp_meta, self.root / "meta.json")

    def _load(self) -> None:
        meta = json.loads((self.root / "meta.json").read_text())
        if meta["capacity"] != self.capacity:
            raise ValueError(
                f"the replay buffer in {self.root} has capacity {meta['capacity']}, not {self.capacity}; "
                "resume with the same preset or start a new run directory"
            )
        self._slots = _current_layout(np.load(self.root / "index.npy"))
        self._size, self._head = int(meta["size"]), int(meta["head"])
        self._next_obs_id = int(meta["next_obs_id"])
        # Observations written after the last flush belong to transitions that were lost with the crash.
        for path in self.obs_dir.glob("*.npz"):
            if int(path.name.split(".")[0]) >= self._next_obs_id:
                path.unlink()

    def _obs_path(self, obs_id: int) -> Path:
        return self.obs_dir / f"{obs_id:09d}.npz"

    def _drop_unreferenced(self) -> None:
        if self._size < self.capacity:
            return
        live = self._slots
        referenced = np.concatenate([live["obs_id"], live["next_obs_id"][live["next_obs_id"] >= 0]])
        oldest = int(referenced.min())
        # Observation ids only grow, so everything below the oldest referenced one is garbage.
        stale = oldest - 1
        while stale >= 0:
            path = self._obs_path(stale)
            if not path.exists():
                break
            path.unlink()
            stale -= 1


def _current_layout(slots: NDArray[np.void]) -> NDArray[np.void]:
    """An index read from disk in today's record layout: fields it lacks (a replay written before they
    existed) are zero, i.e. False for ``demonstrated``."""
    if slots.dtype == TRANSITION_DTYPE:
        return slots
    current = np.zeros(slots.shape, dtype=TRANSITION_DTYPE)
    for name in slots.dtype.names or ():
        if name in (TRANSITION_DTYPE.names or ()):
            current[name] = slots[name]
    return current
