"""What a run leaves behind: every cycle on disk for offline inspection and replay, and the sim judge.

``--record DIR`` writes one folder per cycle::

    cycle_0003/
      frames.json (camera order)   overhead_color.png   overhead_depth.png (uint16)   overhead.json
      heightmaps.npz (colour, valid, depth float32 m)   heightmaps.png   actions.png (ranked, drawn)
      cycle.json (phases, proposed and chosen actions, rejections, outcome, judge facts)

and ``cycles.jsonl`` with one line per cycle. :func:`load_cycle` reads a folder back into frames and
heightmaps. :class:`SimJudge` reads simulator facts (where every object really is) for the report; the
loop never sees them.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import cv2
import numpy as np
import pybullet as p

from adqn.agents import Observation, RankedActions
from adqn.perception.grid import HeightmapSpec
from adqn.perception.heightmap import Heightmaps
from adqn.pickloop.timeline import CycleRecord
from adqn.viz import draw_actions, heightmap_image, write_png
from hardware.types import CameraIntrinsics, RGBDFrame

if TYPE_CHECKING:
    from adqn.sim.env import SimEnv

DEPTH_SCALE = 1e-4  # m per unit of the 16-bit depth PNGs: 0.1 mm, up to 6.5 m
HEIGHTMAP_SCALE = 2  # image pixels per heightmap pixel in the pictures
FELL_BELOW = 0.05  # m below the table top: the object fell off the table


class CycleRecorder:
    """Writes each cycle's frames, heightmaps, actions and outcome under ``root``."""

    def __init__(self, root: Path) -> None:
        self.root = Path(root)
        self.root.mkdir(parents=True, exist_ok=True)
        self._heightmaps: dict[int, Heightmaps] = {}

    def folder(self, index: int) -> Path:
        """The folder of cycle ``index``."""
        return self.root / f"cycle_{index:04d}"

    def observation(self, index: int, observation: Observation) -> None:
        """Save the frames (PNG colour, 16-bit PNG depth, intrinsics and pose JSON) and heightmaps."""
        folder = self.folder(index)
        folder.mkdir(parents=True, exist_ok=True)
        for frame in observation.frames:
            write_png(folder / f"{frame.camera}_color.png", frame.color)
            depth = np.nan_to_num(frame.depth, nan=0.0, posinf=0.0, neginf=0.0)
            units = np.clip(np.round(depth / DEPTH_SCALE), 0, np.iinfo(np.uint16).max).astype(np.uint16)
            if not cv2.imwrite(str(folder / f"{frame.camera}_depth.png"), units):
                raise OSError(f"could not write the depth image of {frame.camera} in {folder}")
            k = frame.intrinsics
            meta = {
                "camera": frame.camera,
                "stamp": frame.stamp,
                "depth_scale": DEPTH_SCALE,
                "intrinsics": {
                    "width": k.width,
                    "height": k.height,
                    "fx": k.fx,
                    "fy": k.fy,
                    "cx": k.cx,
                    "cy": k.cy,
                },
                "T_base_cam": frame.T_base_cam.tolist(),
            }
            (folder / f"{frame.camera}.json").write_text(json.dumps(meta, indent=2) + "\n")
        order = {"cameras": [frame.camera for frame in observation.frames]}
        (folder / "frames.json").write_text(json.dumps(order) + "\n")
        hm = observation.heightmaps
        np.savez_compressed(folder / "heightmaps.npz", color=hm.color, valid=hm.valid, depth=hm.depth)
        (folder / "heightmap_spec.json").write_text(hm.spec.model_dump_json(indent=2) + "\n")
        write_png(folder / "heightmaps.png", heightmap_image(hm, scale=HEIGHTMAP_SCALE))
        self._heightmaps[index] = hm

    def cycle(self, cycle: CycleRecord, proposal: RankedActions | None) -> None:
        """Save the finished cycle as ``cycle.json`` and a line of ``cycles.jsonl``; draw its actions."""
        folder = self.folder(cycle.index)
        folder.mkdir(parents=True, exist_ok=True)
        record: dict[str, Any] = cycle.to_dict()
        record["proposed_actions"] = [] if proposal is None else [a.to_dict() for a in proposal.actions]
        (folder / "cycle.json").write_text(json.dumps(record, indent=2) + "\n")
        with (self.root / "cycles.jsonl").open("a") as log:
            log.write(json.dumps({k: v for k, v in record.items() if k != "proposed_actions"}) + "\n")
        hm = self._heightmaps.pop(cycle.index, None)
        if hm is not None and proposal is not None and proposal.actions:
            image = heightmap_image(hm, scale=HEIGHTMAP_SCALE)
            drawn = draw_actions(
                image, proposal.actions, resolution=hm.spec.resolution, scale=HEIGHTMAP_SCALE
            )
            write_png(folder / "actions.png", drawn)


@dataclass(frozen=True)
class RecordedCycle:
    """One recorded cycle read back: its frames, heightmaps (if observed) and ``cycle.json``."""

    frames: list[RGBDFrame]
    heightmaps: Heightmaps | None
    record: dict[str, Any]


def load_cycle(folder: Path) -> RecordedCycle:
    """Read a cycle folder written by :class:`CycleRecorder`.

    Raises:
        FileNotFoundError: if the folder holds no ``cycle.json``.
    """
    folder = Path(folder)
    path = folder / "cycle.json"
    if not path.is_file():
        raise FileNotFoundError(f"{folder} is not a recorded cycle: it has no cycle.json")
    frames = []
    index = folder / "frames.json"
    names = json.loads(index.read_text())["cameras"] if index.is_file() else []
    for name in names:
        meta = json.loads((folder / f"{name}.json").read_text())
        bgr = cv2.imread(str(folder / f"{name}_color.png"), cv2.IMREAD_COLOR)
        units = cv2.imread(str(folder / f"{name}_depth.png"), cv2.IMREAD_UNCHANGED)
        if bgr is None or units is None:
            raise FileNotFoundError(f"{folder}: the images of camera {name!r} are missing or unreadable")
        frames.append(
            RGBDFrame(
                color=np.asarray(cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB), dtype=np.uint8),
                depth=(units.astype(np.float32) * np.float32(meta["depth_scale"])),
                intrinsics=CameraIntrinsics(**meta["intrinsics"]),
                T_base_cam=np.asarray(meta["T_base_cam"], dtype=np.float64),
                stamp=float(meta["stamp"]),
                camera=name,
            )
        )
    heightmaps = None
    if (folder / "heightmaps.npz").is_file():
        spec = HeightmapSpec.model_validate_json((folder / "heightmap_spec.json").read_text())
        with np.load(folder / "heightmaps.npz") as data:
            heightmaps = Heightmaps(color=data["color"], valid=data["valid"], depth=data["depth"], spec=spec)
    return RecordedCycle(frames=frames, heightmaps=heightmaps, record=json.loads(path.read_text()))


class SimJudge:
    """Where every object of the scene really is, from the simulator: on the table, in the bin or lost.

    It counts objects by their centre: inside the workspace footprint, inside the bin's footprint, or
    elsewhere (pushed off, dropped beside the bin, fallen below the table).
    """

    def __init__(self, env: SimEnv) -> None:
        self.env = env
        self.bodies = list(env.objects)

    def facts(self) -> dict[str, object]:
        """Counts of objects in the workspace, in the bin and lost."""
        places = [self._place(body) for body in self.bodies]
        return {
            "objects": len(self.bodies),
            "in_workspace": places.count("workspace"),
            "in_bin": places.count("bin"),
            "lost": places.count("lost"),
        }

    def summary(self) -> dict[str, object]:
        """The final facts."""
        return self.facts()

    def _place(self, body: int) -> str:
        position, _ = p.getBasePositionAndOrientation(body, physicsClientId=self.env.client)
        xyz = np.asarray(position, dtype=np.float64)
        table = self.env.cell_config.table_height
        if xyz[2] < table - FELL_BELOW:
            return "lost"
        if self.env.cell.world.bin.contains_xy(xyz):
            return "bin"
        if self.env.cell_config.workspace.contains(xyz):
            return "workspace"
        return "lost"
