"""Recorded observations: heightmaps of simulated training-split scenes, saved for calibration and parity.

The int8 variant is calibrated on, and every variant is checked against fp32 on, what the cameras see in
the simulated cell: scenes built from the training split's objects (never the test objects, never the
evaluation cases) and rendered through the same perception as a real cell. Calibration and held-out sets
use disjoint seed ranges, so a variant is never judged on the observations it was calibrated on.

File format (``.npz``, numpy's zip of arrays): ``color`` [N, H, W, 3] uint8, ``valid`` [N, H, W] bool,
``depth`` [N, H, W] float32 metres, ``seeds`` [N] int64 (the scene seed of each observation) and
``meta``, a JSON string: the heightmap spec, the split, the scene kinds and objects per scene, the
camera names and the recording's purpose.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from adqn.perception.grid import HeightmapSpec
from adqn.perception.heightmap import Heightmaps

# Seed ranges of the recordings. The evaluation cases use seeds 20000-49999 with the test objects and the
# pick loop seeds 0-2 with the test objects; these ranges stay clear of both and of each other.
CALIBRATION_SEED = 1_000_000
HELD_OUT_SEED = 2_000_000
KINDS = ("clutter", "adhesive", "stack")


@dataclass(frozen=True)
class ObservationSet:
    """Recorded heightmaps and where they came from.

    Attributes:
        heightmaps: one per scene.
        seeds: the scene seed of each.
        meta: split, kinds, objects per scene, cameras, purpose (see the module docstring).
    """

    heightmaps: list[Heightmaps]
    seeds: list[int]
    meta: dict[str, Any] = field(default_factory=dict)

    def __len__(self) -> int:
        return len(self.heightmaps)

    def head(self, count: int) -> ObservationSet:
        """The first ``count`` observations (the recording's order is its seed order)."""
        return ObservationSet(self.heightmaps[:count], self.seeds[:count], dict(self.meta))

    def origin(self) -> str:
        """One line saying what these observations are, for model cards."""
        meta = self.meta
        seeds = f"seeds {min(self.seeds)}-{max(self.seeds)}" if self.seeds else "no seeds"
        kinds, cameras = "/".join(meta.get("kinds", [])), "+".join(meta.get("cameras", []))
        return (
            f"{len(self)} simulated {meta.get('split', '?')}-split scenes ({kinds}, "
            f"{meta.get('objects', '?')} objects, cameras {cameras}), {seeds}"
        )


def record_observations(
    n: int,
    seed: int,
    split: str = "train",
    *,
    spec: HeightmapSpec | None = None,
    objects: int = 10,
    cameras: Sequence[str] = ("overhead", "oblique"),
    purpose: str = "",
) -> ObservationSet:
    """Render ``n`` simulated scenes (seeds ``seed``..``seed + n - 1``) into heightmaps.

    Scene kinds cycle through clutter, adhesive rows and stacks. The simulator is imported here, not at
    module level, so serving never loads PyBullet.

    Args:
        n: number of scenes (>= 1).
        seed: first scene seed; scene i uses ``seed + i`` (and the cameras' noise seed ``seed``).
        split: the object split, "train" for calibration and parity (the test objects stay unseen).
        spec: the heightmap grid; the default cell's workspace at 2 mm when None.
        objects: objects per scene.
        cameras: the observing cameras.
        purpose: a word for the file's meta ("calibration", "held-out").

    Raises:
        ValueError: for n < 1 or a split other than train/test.
    """
    if n < 1:
        raise ValueError(f"record at least one observation, got n={n}")
    if split not in ("train", "test"):
        raise ValueError(f"split must be 'train' or 'test', got {split!r}")
    from adqn.sim.env import SimEnv
    from hardware.config import CellConfig

    config = CellConfig()
    grid = spec or HeightmapSpec.from_workspace(config.workspace)
    env = SimEnv(config, grid, cameras=tuple(cameras), split=split, seed=seed)
    heightmaps, seeds = [], []
    try:
        for index in range(n):
            scene_seed = seed + index
            env.reset(kind=KINDS[index % len(KINDS)], objects=objects, seed=scene_seed)
            heightmaps.append(env.observe())
            seeds.append(scene_seed)
    finally:
        env.close()
    meta = {
        "spec": grid.model_dump(),
        "split": split,
        "kinds": list(KINDS),
        "objects": objects,
        "cameras": list(cameras),
        "purpose": purpose,
    }
    return ObservationSet(heightmaps, seeds, meta)


def save_observations(observations: ObservationSet, path: Path) -> Path:
    """Write observations as ``.npz`` (see the module docstring); returns the path."""
    if len(observations) == 0:
        raise ValueError("there are no observations to save")
    spec = observations.heightmaps[0].spec
    meta = {**observations.meta, "spec": spec.model_dump()}
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("wb") as stream:
        np.savez_compressed(
            stream,
            color=np.stack([h.color for h in observations.heightmaps]),
            valid=np.stack([h.valid for h in observations.heightmaps]),
            depth=np.stack([h.depth for h in observations.heightmaps]),
            seeds=np.asarray(observations.seeds, dtype=np.int64),
            meta=np.asarray(json.dumps(meta)),
        )
    return path


def load_observations(path: Path) -> ObservationSet:
    """Read observations written by :func:`save_observations`.

    Raises:
        FileNotFoundError: if there is no file.
        ValueError: if the file lacks an array or its shapes disagree.
    """
    if not path.is_file():
        raise FileNotFoundError(f"no recorded observations at {path}: record them with record_observations")
    with np.load(path, allow_pickle=False) as data:
        missing = [k for k in ("color", "valid", "depth", "seeds", "meta") if k not in data.files]
        if missing:
            raise ValueError(f"{path} is not an observation recording: it lacks {', '.join(missing)}")
        color, valid, depth = data["color"], data["valid"], data["depth"]
        seeds = [int(s) for s in data["seeds"]]
        meta = json.loads(str(data["meta"]))
    if not (len(color) == len(valid) == len(depth) == len(seeds)):
        raise ValueError(f"{path}: the arrays hold different numbers of observations")
    spec = HeightmapSpec.model_validate(meta["spec"])
    heightmaps = [
        Heightmaps(color=color[i], valid=valid[i], depth=depth[i].astype(np.float32), spec=spec)
        for i in range(len(seeds))
    ]
    return ObservationSet(heightmaps, seeds, meta)
