"""A run as a Rerun recording: every cycle's views, heightmaps, Q maps, actions, phases and joint states.

Entities (base frame: x forward, y left, z up, metres)::

    base/cameras/NAME            camera pose (T_base_cam) and pinhole; .../color, .../depth images
    base/heightmap               the colour heightmap as 3-D points at their heights
    base/proposals               the ranked actions' positions, labelled rank: primitive Q
    base/action, .../gripper     the chosen action as a TCP pose and the 2F-85's fingers open to its width
    base/push                    a chosen shift's push vector
    heightmap/color, /height     the heightmaps as images; /actions the ranked actions drawn on them
    heightmap/shift_q, /grasp_q  Q maps of the chosen rotation (one colour scale for both)
    timeline/phase, /outcome     each phase at its start, each cycle's outcome at its end (text)
    timeline/cycle_s             each cycle's duration
    arm/joints                   joint positions (rad) on the cell's clock

Timelines: ``cycle`` (the cycle number), ``cell_time`` (the pick loop's cell timeline: the sum of the
phases so far, the clock its report uses) and ``arm_clock`` (the cell's clock, for the joint states).
"""

from __future__ import annotations

from pathlib import Path
from types import TracebackType
from typing import Any

import numpy as np
from numpy.typing import NDArray

from adqn.actions import Action, Primitive
from adqn.client import action_from_json
from adqn.perception.heightmap import Heightmaps
from adqn.recording.cycle_data import CycleData, JointSamples, RotationQ
from adqn.recording.sdk import APPLICATION_ID, import_rerun
from adqn.viz import GRASP_COLOR, SHIFT_COLOR, colorize, draw_actions, heightmap_image
from hardware.config import GripperConfig
from hardware.types import RGBDFrame

DEPTH_UNITS_PER_M = 10_000  # camera depth stored as uint16 of 0.1 mm, as the record folders store it
HEIGHT_RANGE = (0.0, 0.15)  # m: the colour scale of the height heightmap, as in the pictures
POINT_STRIDE = 2  # every second heightmap pixel in each direction as a 3-D point
_JAWS = GripperConfig()  # the 2F-85 as the cell's configuration describes it
FINGER_HALF = (
    _JAWS.finger_thickness / 2,
    _JAWS.finger_width / 2,
    0.02,
)  # m: a fingertip pad's half sizes (drawn)
GRIPPER_WIDTH = _JAWS.max_width  # m: the jaws' full opening, drawn when an action gives no width
ACTION_ENTITIES = ("base/action", "base/action/gripper", "base/push")


class RunLog:
    """Writes cycles into an ``.rrd`` file as they come (see the module docstring for the layout).

    Args:
        path: the ``.rrd`` to write (replaced).
        name: the recording's name in the viewer.

    Raises:
        ViewerUnavailableError: if rerun-sdk is not installed.
    """

    def __init__(self, path: Path, *, name: str) -> None:
        self._rr = import_rerun()
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._stream = self._rr.RecordingStream(APPLICATION_ID)
        self._stream.save(str(self.path))
        self._stream.send_recording_name(name)
        self._cell_time = 0.0  # the cell timeline at the start of the next cycle
        self._joints_named = False
        rr = self._rr
        self._log("base", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        self._log("heightmap", rr.ViewCoordinates.RIGHT_HAND_Y_DOWN, static=True)

    def __enter__(self) -> RunLog:
        return self

    def __exit__(
        self, kind: type[BaseException] | None, err: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.close()

    def close(self) -> None:
        """Flush everything to the file and close it."""
        self._stream.flush()
        self._stream.disconnect()

    def log_cycle(self, cycle: CycleData) -> None:
        """Log one finished cycle; cycles must come in order."""
        phases: list[dict[str, Any]] = list(cycle.record.get("phases") or [])
        starts = self._cell_time + np.concatenate([[0.0], np.cumsum([p["duration_s"] for p in phases])])
        seen = next((i for i, p in enumerate(phases) if p["kind"] == "capture"), 0)
        acted = next(
            (i for i, p in enumerate(phases) if i > seen and p["kind"] in ("motion", "gripper")), seen
        )
        self._at(cycle.index, float(starts[seen] if phases else self._cell_time))
        for name in ACTION_ENTITIES:  # nothing of the last cycle's action stays on screen
            self._log(name, self._rr.Clear(recursive=False))
        for frame in cycle.frames:
            self._log_frame(frame)
        if cycle.heightmaps is not None:
            self._log_heightmaps(cycle.heightmaps, _actions(cycle.record.get("proposed_actions")))
        if cycle.q_maps is not None:
            self._log_q_maps(cycle.q_maps)
        self._log_proposals(_actions(cycle.record.get("proposed_actions")))
        chosen = _actions([cycle.record["action"]] if cycle.record.get("action") else [])
        if chosen:
            self._at(cycle.index, float(starts[acted] if phases else self._cell_time))
            self._log_action(chosen[0])
        self._log_phases(cycle.index, phases, starts)
        self._at(cycle.index, float(starts[-1]))
        self._log_outcome(cycle.record)
        if cycle.joints is not None:
            self._log_joints(cycle.index, cycle.joints)
        self._cell_time = float(starts[-1])

    def _log(self, entity: str, value: Any, *, static: bool = False) -> None:
        self._stream.log(entity, value, static=static)

    def _at(self, index: int, cell_time: float) -> None:
        self._stream.set_time("cycle", sequence=index)
        self._stream.set_time("cell_time", duration=cell_time)

    def _log_frame(self, frame: RGBDFrame) -> None:
        rr, root = self._rr, f"base/cameras/{frame.camera}"
        T = np.asarray(frame.T_base_cam, dtype=np.float64)
        self._log(root, rr.Transform3D(translation=T[:3, 3], mat3x3=T[:3, :3]))
        k = frame.intrinsics
        K = np.array([[k.fx, 0.0, k.cx], [0.0, k.fy, k.cy], [0.0, 0.0, 1.0]])
        pinhole = rr.Pinhole(
            image_from_camera=K, resolution=[k.width, k.height], camera_xyz=rr.ViewCoordinates.RDF
        )
        self._log(root, pinhole)
        self._log(f"{root}/color", rr.Image(frame.color).compress(jpeg_quality=95))
        depth = np.nan_to_num(np.asarray(frame.depth, dtype=np.float64), nan=0.0, posinf=0.0, neginf=0.0)
        units = np.clip(np.round(depth * DEPTH_UNITS_PER_M), 0, np.iinfo(np.uint16).max).astype(np.uint16)
        self._log(f"{root}/depth", rr.DepthImage(units, meter=DEPTH_UNITS_PER_M))

    def _log_heightmaps(self, hm: Heightmaps, proposals: list[Action]) -> None:
        rr, spec = self._rr, hm.spec
        color = hm.color.copy()
        color[~hm.valid] = 0
        self._log("heightmap/color", rr.Image(color))
        height = np.where(hm.valid, hm.depth, np.nan).astype(np.float32)
        self._log("heightmap/height", rr.DepthImage(height, meter=1.0, depth_range=HEIGHT_RANGE))
        drawn = draw_actions(heightmap_image(hm, scale=1), proposals, resolution=spec.resolution)
        self._log("heightmap/actions", rr.Image(drawn))
        rows, cols = np.nonzero(hm.valid[::POINT_STRIDE, ::POINT_STRIDE])
        rows, cols = rows * POINT_STRIDE, cols * POINT_STRIDE
        # The one pixel-to-base mapping, on whole arrays of pixels at once.
        points = spec.pixel_to_base(rows, cols, hm.depth[rows, cols])  # type: ignore[arg-type]
        self._log("base/heightmap", rr.Points3D(points.T, colors=hm.color[rows, cols], radii=spec.resolution))

    def _log_q_maps(self, q: RotationQ) -> None:
        both = np.concatenate([q.shift_q.ravel(), q.grasp_q.ravel()])
        finite = both[np.isfinite(both)]
        lo, hi = (float(finite.min()), float(finite.max())) if finite.size else (0.0, 1.0)
        for name, values in (("shift_q", q.shift_q), ("grasp_q", q.grasp_q)):
            self._log(f"heightmap/{name}", self._rr.Image(colorize(values, lo=lo, hi=hi)))

    def _log_proposals(self, proposals: list[Action]) -> None:
        if not proposals:
            self._log("base/proposals", self._rr.Clear(recursive=False))
            return
        points = np.array([a.position for a in proposals])
        labels = [f"{rank + 1}: {a.primitive.value} {a.score:.3f}" for rank, a in enumerate(proposals)]
        colors = [GRASP_COLOR if a.primitive is Primitive.GRASP else SHIFT_COLOR for a in proposals]
        self._log("base/proposals", self._rr.Points3D(points, labels=labels, colors=colors, radii=0.003))

    def _log_action(self, action: Action) -> None:
        rr = self._rr
        pose = rr.Transform3D(translation=action.position, quaternion=rr.Quaternion(xyzw=action.quat_xyzw))
        self._log("base/action", pose)
        # The TCP frame: x is the jaws' closing axis, z points down the approach; fingers reach up (-z).
        half = 0.5 * (action.width or GRIPPER_WIDTH) + FINGER_HALF[0]
        if action.primitive is Primitive.SHIFT:
            half = FINGER_HALF[0]  # a shift pushes with the jaws closed
        centers = [[half, 0.0, -FINGER_HALF[2]], [-half, 0.0, -FINGER_HALF[2]]]
        colour = GRASP_COLOR if action.primitive is Primitive.GRASP else SHIFT_COLOR
        fingers = rr.Boxes3D(centers=centers, half_sizes=[FINGER_HALF] * 2, colors=[colour])
        self._log("base/action/gripper", fingers)
        if action.push is not None:
            arrow = rr.Arrows3D(origins=[action.position], vectors=[action.push], colors=[SHIFT_COLOR])
            self._log("base/push", arrow)

    def _log_phases(self, index: int, phases: list[dict[str, Any]], starts: NDArray[np.float64]) -> None:
        for phase, start in zip(phases, starts, strict=False):
            self._at(index, float(start))
            text = f"{phase['name']} ({phase['kind']}, {phase['duration_s']:.3f} s)"
            self._log("timeline/phase", self._rr.TextLog(text, level="INFO"))

    def _log_outcome(self, record: dict[str, Any]) -> None:
        rank, proposed = record.get("rank"), record.get("proposed", 0)
        chosen = "" if rank is None else f", rank {rank + 1} of {proposed}"
        detail = f": {record['detail']}" if record.get("detail") else ""
        text = f"cycle {record['index']}: {record['outcome']}{chosen}{detail}"
        level = "WARN" if record["outcome"] in ("missed", "dropped", "fault") else "INFO"
        self._log("timeline/outcome", self._rr.TextLog(text, level=level))
        self._log("timeline/cycle_s", self._rr.Scalars(float(record.get("duration_s", 0.0))))

    def _log_joints(self, index: int, joints: JointSamples) -> None:
        rr, n = self._rr, len(joints.times)
        if n == 0:
            return
        if not self._joints_named:
            names = [f"joint{i + 1}" for i in range(joints.positions.shape[1])]
            self._log("arm/joints", rr.SeriesLines(names=names), static=True)
            self._joints_named = True
        self._stream.send_columns(
            "arm/joints",
            indexes=[
                rr.TimeColumn("arm_clock", duration=joints.times),
                rr.TimeColumn("cycle", sequence=np.full(n, index, dtype=np.int64)),
            ],
            columns=rr.Scalars.columns(scalars=joints.positions),
        )


def _actions(dicts: list[dict[str, Any]] | None) -> list[Action]:
    """Actions from their ``Action.to_dict`` form (cycle.json), through the client's one JSON reader."""
    return [
        action_from_json({**d, "pose": {"position": d["position"], "quat_xyzw": d["quat_xyzw"]}})
        for d in dicts or []
    ]
