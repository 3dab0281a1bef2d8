"""How the pick loop observes and when it stops: :class:`LoopConfig`, built once and passed down."""

from __future__ import annotations

import math
from dataclasses import dataclass

from adqn.agents import OBJECT_HEIGHT

D435_FRAME_TIME = 1.0 / 30.0  # s: one frame of a RealSense D435 at 30 fps


@dataclass(frozen=True)
class LoopConfig:
    """How the loop observes and when it stops.

    Attributes:
        cameras: the cell's cameras to observe with (fixed ones, or one on the flange).
        top_k: ranked actions asked of the decider.
        max_picks: stop after this many gripper-verified picks (None: no limit).
        max_duration: stop once the run's serial time reaches this many seconds (None: no limit).
        max_actions: stop after this many executed primitives (None: no limit).
        capture_time_per_frame: seconds counted per captured frame (a real D435: 1/30 s); None counts
            the measured wall time of ``capture()`` (a real cell). A simulator's rendering time is not a
            camera's time, so simulated runs should count a real camera's.
        clear_pixels: fewer heightmap pixels than this above ``object_height`` means no object.
        clear_observations: consecutive clear observations that end the run.
        min_coverage: an observation must see at least this fraction of the workspace.
        max_bad_observations: re-observe this many times in a row after a bad observation, then stop.
        max_idle_observations: consecutive observations without an executable action before stopping.
        object_height: m above the table that counts as an object.
        pipeline: capture the next observation during the carry, once the arm has left the fixed
            cameras' view, and decide on it in a worker thread while the arm carries and releases
            (False: one step after another, the loop to compare with).
        blend: move like a fast cell: grasps pass the pre-grasp pose descending and lift straight into
            the carry (:mod:`hardware.blending`), and jaws that can move while the arm does open to the
            grasp width during the approach and, above the bin, during the end of the carry, the arm
            leaving once they have let go (:mod:`adqn.pickloop.overlap`) and the release confirmed during
            the next approach (:mod:`adqn.pickloop.release`); False (default): every segment
            from rest to rest, then the jaws - blended grasps lost the learned policy grasp success
            (BENCHMARKS.md, pick loop).
        level_table: level each camera's view on the table before fusion, correcting a believed tilt
            and height a calibration left wrong (:mod:`adqn.perception.leveling`); False (default): fuse
            with the poses as given.
        jaw_clearance: open each grasp only as wide as the heightmap shows the object between the
            fingers, plus this much beside each pad, m (:mod:`adqn.pickloop.jaws`); None (default): open
            the whole stroke.
    """

    cameras: tuple[str, ...] = ("overhead", "oblique")
    top_k: int = 10
    max_picks: int | None = None
    max_duration: float | None = None
    max_actions: int | None = 30
    capture_time_per_frame: float | None = D435_FRAME_TIME
    clear_pixels: int = 20
    clear_observations: int = 2
    min_coverage: float = 0.5
    max_bad_observations: int = 2
    max_idle_observations: int = 3
    object_height: float = OBJECT_HEIGHT
    pipeline: bool = True
    blend: bool = False
    level_table: bool = False
    jaw_clearance: float | None = None

    def __post_init__(self) -> None:
        if not self.cameras:
            raise ValueError("the loop needs at least one camera name")
        if self.top_k < 1:
            raise ValueError(f"top_k must be at least 1, got {self.top_k}")
        for name in ("max_picks", "max_actions"):
            value = getattr(self, name)
            if value is not None and value < 1:
                raise ValueError(f"{name} must be at least 1 (or None for no limit), got {value}")
        if self.max_duration is not None and not self.max_duration > 0:
            raise ValueError(f"max_duration must be positive seconds, got {self.max_duration}")
        per_frame = self.capture_time_per_frame
        if per_frame is not None and not (math.isfinite(per_frame) and per_frame >= 0):
            raise ValueError(f"capture_time_per_frame must be >= 0 s (or None: measured), got {per_frame}")
        if self.jaw_clearance is not None and not (
            math.isfinite(self.jaw_clearance) and self.jaw_clearance >= 0
        ):
            raise ValueError(f"jaw_clearance must be >= 0 m (or None: open fully), got {self.jaw_clearance}")
        if not 0.0 <= self.min_coverage <= 1.0:
            raise ValueError(f"min_coverage is a fraction in [0, 1], got {self.min_coverage}")
        if self.clear_observations < 1 or self.max_bad_observations < 0 or self.max_idle_observations < 1:
            raise ValueError(
                "clear_observations and max_idle_observations must be >= 1, max_bad_observations >= 0"
            )
