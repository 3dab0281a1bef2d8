"""The cameras a server knows by name: hand-eye calibration files, fixed and flange-mounted.

``adqn serve --calibration FILE`` (repeatable) loads files written by ``adqn calibrate``. An eye-to-hand
file holds a fixed camera's T_base_cam: a request names that camera (``"camera": "overhead"``) instead of
sending the pose. An eye-in-hand file holds T_flange_cam: a request sends the flange pose at capture time,
naming the camera when the server knows several. ``NAME=FILE`` names a camera; a bare ``FILE`` is named
after the file (``overhead.yaml`` -> ``overhead``).

The cameras a cell file (``adqn serve --cell``) lists are known by name too, at their nominal (as mounted,
not measured) poses: a calibration file of the same name replaces one, and every answer that used a
nominal pose warns, since a few millimetres of mount error move every grasp by as much.
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from hardware.calibration_file import read_calibration
from hardware.transforms import Matrix4
from server.decode import InputError, MissingCalibrationError
from server.schemas import PoseSource, ViewIn

_NAME = re.compile(r"^[A-Za-z0-9_.-]{1,64}$")


@dataclass(frozen=True)
class CameraCalibrations:
    """The calibrated cameras of a server, by name.

    Attributes:
        fixed: T_base_cam of each eye-to-hand camera.
        flange: T_flange_cam of each eye-in-hand camera.
        files: the calibration file (or cell file) of each camera.
        nominal: the cameras whose pose is a cell file's nominal mount, not a calibration.
    """

    fixed: dict[str, Matrix4] = field(default_factory=dict)
    flange: dict[str, Matrix4] = field(default_factory=dict)
    files: dict[str, Path] = field(default_factory=dict)
    nominal: frozenset[str] = frozenset()

    def names(self) -> str:
        """The cameras for messages: ``overhead (fixed), wrist (flange)`` or ``none``."""
        listed = [f"{name} (fixed)" for name in self.fixed] + [f"{name} (flange)" for name in self.flange]
        return ", ".join(listed) or "none"

    def camera_pose(self, view: ViewIn, *, index: int) -> Matrix4:
        """T_base_cam of a view: sent, from a named fixed camera, or from the flange pose and a flange
        camera's calibration (the only one, or the one it names).

        Raises:
            MissingCalibrationError: if the view sends the flange pose and the server has no flange camera.
            InputError: if it names a camera the server does not know, gives a fixed camera a flange
                pose, or sends a flange pose without naming one of several flange cameras.
        """
        if view.T_base_cam is not None:
            return np.asarray(view.T_base_cam, dtype=np.float64)
        if view.camera is not None and view.camera in self.fixed:
            if view.T_base_flange is not None:
                raise InputError(
                    f"view {index}: camera {view.camera!r} is fixed (eye-to-hand): leave T_base_flange out"
                )
            return self.fixed[view.camera].copy()
        if view.camera is not None and view.camera not in self.flange:
            raise InputError(
                f"view {index} names camera {view.camera!r}, but this server knows: {self.names()}: start "
                "it with --calibration NAME=FILE, or send T_base_cam"
            )
        if view.T_base_flange is None:
            raise InputError(f"view {index}: camera {view.camera!r} is on the flange: send T_base_flange")
        return np.asarray(view.T_base_flange, dtype=np.float64) @ self._flange_mount(view.camera, index)

    def pose_source(self, view: ViewIn) -> PoseSource:
        """Where :meth:`camera_pose` takes the view's pose from (the response's ``pose_from``)."""
        if view.T_base_cam is not None:
            return "request"
        nominal = self.nominal_camera(view)
        if view.camera in self.fixed:
            return "cell file" if nominal else "calibration"
        return "flange and cell file" if nominal else "flange and calibration"

    def nominal_camera(self, view: ViewIn) -> str | None:
        """The camera whose nominal cell-file pose ``view`` is placed with (None: sent or calibrated)."""
        if view.T_base_cam is not None:
            return None
        name = view.camera if view.camera is not None else next(iter(self.flange), None)
        return name if name in self.nominal else None

    def _flange_mount(self, camera: str | None, index: int) -> Matrix4:
        if camera is not None:
            return self.flange[camera]
        if not self.flange:
            raise MissingCalibrationError(
                f"view {index} gives T_base_flange, but this server has no hand-eye calibration "
                "(start it with --calibration or ADQN_CALIBRATION): send T_base_cam instead"
            )
        if len(self.flange) > 1:
            raise InputError(
                f"view {index} gives T_base_flange, but this server has several flange cameras "
                f"({', '.join(self.flange)}): name one with 'camera'"
            )
        return next(iter(self.flange.values()))


def load_calibrations(entries: Sequence[str | Path], *, cell: Path | None = None) -> CameraCalibrations:
    """The cameras of ``--calibration`` entries (``FILE`` or ``NAME=FILE``), read by the hardware layer's
    one calibration-file reader, over those the ``cell`` file lists at their nominal poses.

    A file that names no mode is taken as eye-in-hand, as the hardware layer does.

    Raises:
        ValueError: if a file is missing or unreadable, a name is not a plain name or is given twice.
    """
    fixed, flange, files = _cell_cameras(cell)
    nominal = set(files)
    for entry in entries:
        name, path = _split(str(entry))
        try:
            record = read_calibration(path)
        except FileNotFoundError as err:
            raise ValueError(f"{err}, or leave out --calibration / ADQN_CALIBRATION") from err
        if name in nominal:  # measured replaces nominal
            nominal.discard(name)
            fixed.pop(name, None)
            flange.pop(name, None)
        elif name in fixed or name in flange:
            raise ValueError(f"camera {name!r} is calibrated twice: give each file its own NAME=FILE")
        if record.mode == "eye_to_hand":
            fixed[name] = record.camera_pose()
        elif record.mode in (None, "eye_in_hand"):
            flange[name] = np.asarray(record.T, dtype=np.float64)
        else:
            raise ValueError(f"calibration file {path} has mode {record.mode!r}: eye_in_hand or eye_to_hand")
        files[name] = path
    return CameraCalibrations(fixed=fixed, flange=flange, files=files, nominal=frozenset(nominal))


def _cell_cameras(cell: Path | None) -> tuple[dict[str, Matrix4], dict[str, Matrix4], dict[str, Path]]:
    """(fixed, flange, files) of the cameras ``cell`` lists itself (not the defaults it falls back on)."""
    fixed: dict[str, Matrix4] = {}
    flange: dict[str, Matrix4] = {}
    if cell is None:
        return fixed, flange, {}
    from hardware.real_config import load_cell_config

    config = load_cell_config(cell)
    listed = config.cameras if "cameras" in config.model_fields_set else []
    for mount in listed:
        (fixed if mount.mount == "fixed" else flange)[mount.name] = mount.T_mount_cam
    return fixed, flange, {mount.name: cell for mount in listed}


def _split(entry: str) -> tuple[str, Path]:
    """(camera name, file) of ``NAME=FILE`` or ``FILE`` (named after the file's stem)."""
    name, sep, rest = entry.partition("=")
    if sep and _NAME.match(name) and not Path(entry).exists():
        return name, Path(rest)
    path = Path(entry)
    if not _NAME.match(path.stem):
        raise ValueError(
            f"calibration file {path}: its name {path.stem!r} is no camera name (letters, digits, _ . -): "
            "give it as NAME=FILE"
        )
    return path.stem, path
