"""A simulated cell that differs from what it believes: the errors a real cell has, for robustness tests.

A :class:`Perturbation` names how far the cell is off, key by key (:data:`KEYS`): a camera calibration
that is wrong by ``camera_mm`` and ``camera_deg`` (the scene is rendered from the true pose, the frames
carry the believed one, so heightmaps are fused with the wrong pose, as a calibration error does), depth
noise and holes as multiples of the D435 model of :mod:`hardware.pybullet.camera`, cameras that really are
higher or more tilted (the calibration knows), and a brighter, darker or colour-cast image. Directions,
axes and casts are drawn per camera from the run's seed, so a run is reproducible and every method sees the
same cell in the same run. :func:`perturb_cell` applies one to a simulated cell; a neutral perturbation
changes nothing. Training can draw a fresh one per episode (:meth:`Perturbation.sample`).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, fields, replace

import numpy as np
from numpy.typing import NDArray

from hardware.config import CameraMount
from hardware.pybullet.camera import SimCamera
from hardware.pybullet.cell import SimCell
from hardware.transforms import Matrix4, make_transform, matrix_to_quat
from hardware.types import RGBDFrame

# key: (neutral value, lowest, highest, what it means)
KEYS: dict[str, tuple[float, float, float, str]] = {
    "camera_mm": (0.0, 0.0, 50.0, "calibration translation error in mm, random direction per camera"),
    "camera_deg": (0.0, 0.0, 10.0, "calibration rotation error in deg, random axis per camera"),
    "depth_noise": (1.0, 0.0, 10.0, "depth noise sigma as a multiple of the D435 model's"),
    "depth_holes": (1.0, 1.0, 5.0, "width of depth holes as a multiple of the D435 model's, a whole number"),
    "height_mm": (
        0.0,
        -200.0,
        300.0,
        "cameras raised in mm, still aimed at the same point, and calibrated there",
    ),
    "tilt_deg": (0.0, 0.0, 40.0, "cameras swung further from vertical about their aim point, and calibrated"),
    "brightness": (1.0, 0.2, 3.0, "gain on the colour image's intensity"),
    "color_cast": (0.0, 0.0, 0.5, "per-channel colour gain error up to this fraction, random per camera"),
}


class PerturbationError(ValueError):
    """A perturbation key or value that is not understood or out of range."""


def valid_keys() -> str:
    """Every key with its range and meaning, for error messages and help."""
    return "; ".join(f"{k} in [{lo:g}, {hi:g}]: {what}" for k, (_, lo, hi, what) in KEYS.items())


@dataclass(frozen=True)
class Perturbation:
    """How far the simulated cell is from what it believes (see :data:`KEYS`; defaults change nothing).

    Raises:
        PerturbationError: for a value outside its range, or a depth_holes that is not a whole number.
    """

    camera_mm: float = 0.0
    camera_deg: float = 0.0
    depth_noise: float = 1.0
    depth_holes: float = 1.0
    height_mm: float = 0.0
    tilt_deg: float = 0.0
    brightness: float = 1.0
    color_cast: float = 0.0

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            _, lo, hi, _ = KEYS[f.name]
            if not np.isfinite(value) or not lo <= value <= hi:
                raise PerturbationError(f"perturbation {f.name}={value:g} is out of range [{lo:g}, {hi:g}]")
        if self.depth_holes != round(self.depth_holes):
            raise PerturbationError(f"perturbation depth_holes={self.depth_holes:g} must be a whole number")

    @classmethod
    def from_mapping(cls, values: Mapping[str, float]) -> Perturbation:
        """A perturbation from ``{key: value}``; unnamed keys stay neutral.

        Raises:
            PerturbationError: for an unknown key (the message lists the valid ones) or a bad value.
        """
        unknown = sorted(set(values) - set(KEYS))
        if unknown:
            raise PerturbationError(f"unknown perturbation key(s) {unknown}; valid keys: {valid_keys()}")
        return cls(**{k: float(v) for k, v in values.items()})

    @property
    def is_neutral(self) -> bool:
        """Whether this changes nothing."""
        return self == Perturbation()

    def changes(self) -> dict[str, float]:
        """The keys that differ from neutral, with their values."""
        return {k: v for k, v in asdict(self).items() if v != KEYS[k][0]}

    def describe(self) -> str:
        """One line: ``camera_mm=3 depth_noise=2``, or ``none``."""
        return " ".join(f"{k}={v:g}" for k, v in self.changes().items()) or "none"

    def sample(self, rng: np.random.Generator) -> Perturbation:
        """A perturbation with each key drawn uniformly between neutral and this one's value (domain
        randomisation: this one gives the widest errors)."""
        drawn = {}
        for key, value in asdict(self).items():
            level = float(rng.uniform(min(KEYS[key][0], value), max(KEYS[key][0], value)))
            drawn[key] = float(round(level)) if key == "depth_holes" else level
        return Perturbation(**drawn)


def parse_perturbations(items: Sequence[str]) -> Perturbation:
    """``KEY=VALUE`` items (``--perturb camera_mm=3 --perturb tilt_deg=15``) as one perturbation.

    Raises:
        PerturbationError: for a malformed item, a repeated or unknown key, or a value out of range.
    """
    values: dict[str, float] = {}
    for item in items:
        key, sep, text = item.partition("=")
        key = key.strip()
        if not sep or not key:
            raise PerturbationError(f"perturbation {item!r}: expected KEY=VALUE; valid keys: {valid_keys()}")
        if key in values:
            raise PerturbationError(f"perturbation {key!r} is given twice")
        try:
            values[key] = float(text)
        except ValueError:
            raise PerturbationError(f"perturbation {item!r}: {text!r} is not a number") from None
    return Perturbation.from_mapping(values)


@dataclass(frozen=True)
class ViewErrors:
    """What one perturbed camera's frames get wrong after rendering (drawn once per run).

    Attributes:
        T_cam_believed: the believed optical frame in the true one (identity: calibrated exactly).
        gains: RGB gains of the colour image (brightness times the colour cast).
        hole_growth: pixels every invalid depth region grows by on each side.
    """

    T_cam_believed: Matrix4
    gains: NDArray[np.float64]
    hole_growth: int

    def apply(self, frame: RGBDFrame) -> RGBDFrame:
        """The frame as the perturbed cell delivers it: believed pose, grown holes, shifted colours."""
        color = frame.color
        if not np.allclose(self.gains, 1.0):
            color = np.clip(color.astype(np.float32) * self.gains.astype(np.float32), 0, 255).astype(np.uint8)
        depth = frame.depth
        if self.hole_growth > 0:
            depth = np.where(_grow(~(depth > 0), self.hole_growth), np.float32(0.0), depth)
        pose = frame.T_base_cam @ self.T_cam_believed
        return replace(frame, color=color, depth=depth, T_base_cam=pose)


def perturb_cell(
    cell: SimCell, perturbation: Perturbation, *, cameras: Sequence[str], seed: int
) -> dict[str, ViewErrors]:
    """Put ``perturbation`` into a simulated cell: re-mount and re-noise its ``cameras`` in place (from
    their configured mounts) and return what each camera's frames must get wrong after rendering (pass
    every frame through ``errors[frame.camera].apply``).

    Args:
        cell: the connected simulated cell (its camera objects are replaced).
        perturbation: how far off the cell is.
        cameras: the observing cameras, each drawing its own directions from ``seed`` and its index.
        seed: the run's seed.
    """
    errors = {}
    for index, name in enumerate(cameras):
        rng = np.random.default_rng([seed, index, 0x9E7])
        errors[name] = _view_errors(perturbation, rng)
        old = cell.cameras[name]
        assert isinstance(old, SimCamera)  # a simulated cell has simulated cameras
        # From the configured mount: a cell perturbed before (domain randomisation) is not compounded.
        mount = moved_mount(cell.config.camera(name), perturbation, table_height=cell.config.table_height)
        if mount != old.mount:
            camera = SimCamera(
                cell.world, mount, clock=cell.clock, flange_pose=old.flange_pose, seed=seed + index
            )
            camera.connect()
            cell.cameras[name] = camera
    return errors


def moved_mount(mount: CameraMount, perturbation: Perturbation, *, table_height: float) -> CameraMount:
    """A camera mount raised, tilted and re-noised as ``perturbation`` says (unchanged when neutral).

    A fixed camera swings about the point where its optical axis meets the table, about the horizontal
    axis that lowers it (the optical x axis), then rises along its line of sight to that point; it keeps
    aiming there. Flange cameras move with the arm and are only re-noised.
    """
    update: dict[str, object] = {}
    if perturbation.depth_noise != 1.0:
        update["subpixel"] = mount.subpixel * perturbation.depth_noise  # sigma_z is proportional to it
    fixed = mount.mount == "fixed"
    if fixed and (perturbation.tilt_deg != 0.0 or perturbation.height_mm != 0.0):
        T = mount.T_mount_cam
        eye, axis = T[:3, 3], T[:3, 2]
        target = eye + axis * (table_height - eye[2]) / axis[2]
        turn = _tilt(T[:3, 0], np.radians(perturbation.tilt_deg), eye - target)
        offset = turn @ (eye - target)
        offset *= (offset[2] + perturbation.height_mm / 1000.0) / offset[2]
        update["position"] = tuple(float(v) for v in target + offset)
        update["quat_xyzw"] = tuple(float(v) for v in matrix_to_quat(turn @ T[:3, :3]))
    return mount.model_copy(update=update) if update else mount


def _tilt(axis: NDArray[np.float64], angle: float, offset: NDArray[np.float64]) -> NDArray[np.float64]:
    """The rotation by ``angle`` about ``axis`` in the sense that leaves ``offset`` lower (+ on a tie)."""
    plus, minus = _rotation(axis * angle), _rotation(-axis * angle)
    return minus if (minus @ offset)[2] < (plus @ offset)[2] - 1e-9 else plus


def _view_errors(perturbation: Perturbation, rng: np.random.Generator) -> ViewErrors:
    """One camera's draws: the calibration error's direction and axis and its colour cast."""
    direction, axis = _unit(rng), _unit(rng)
    cast = rng.uniform(-1.0, 1.0, size=3)
    rotation = _rotation(axis * np.radians(perturbation.camera_deg))
    T = make_transform(rotation, direction * perturbation.camera_mm / 1000.0)
    gains = perturbation.brightness * (1.0 + perturbation.color_cast * cast)
    return ViewErrors(T_cam_believed=T, gains=gains, hole_growth=int(perturbation.depth_holes) - 1)


def _unit(rng: np.random.Generator) -> NDArray[np.float64]:
    v = rng.standard_normal(3)
    return np.asarray(v / np.linalg.norm(v), dtype=np.float64)


def _rotation(rotvec: NDArray[np.float64]) -> NDArray[np.float64]:
    """Rodrigues: the rotation matrix of a rotation vector (axis times angle in radians)."""
    angle = float(np.linalg.norm(rotvec))
    if angle == 0.0:
        return np.eye(3)
    k = rotvec / angle
    K = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    return np.asarray(np.eye(3) + np.sin(angle) * K + (1.0 - np.cos(angle)) * K @ K, dtype=np.float64)


def _grow(mask: NDArray[np.bool_], pixels: int) -> NDArray[np.bool_]:
    """``mask`` grown by ``pixels`` 4-neighbour steps."""
    grown = mask.copy()
    for _ in range(pixels):
        step = grown.copy()
        step[1:, :] |= grown[:-1, :]
        step[:-1, :] |= grown[1:, :]
        step[:, 1:] |= grown[:, :-1]
        step[:, :-1] |= grown[:, 1:]
        grown = step
    return grown
