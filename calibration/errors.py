"""The exceptions of the calibration package: one base, ``CalibrationError``, and a subclass per refusal."""

from __future__ import annotations


class CalibrationError(RuntimeError):
    """A calibration could not be computed or did not pass its checks."""


class InvalidSampleError(CalibrationError, ValueError):
    """A sample or a recorded file is malformed (NaN pose, wrong image type, missing file)."""


class CalibrationFileError(CalibrationError, ValueError):
    """A calibration file is malformed, of an unknown format, or internally inconsistent."""


class BoardNotFoundError(CalibrationError):
    """The calibration board was not detected in any image."""


class TooFewViewsError(CalibrationError):
    """Fewer views survived detection and screening than the solver needs."""


class DegenerateMotionError(CalibrationError):
    """The robot motions do not constrain the hand-eye transform (e.g. all rotations about one axis)."""


class SolverError(CalibrationError):
    """No closed-form method produced a valid transform, or the refinement failed."""


class QualityCheckError(CalibrationError):
    """A result failed its quality checks; it is not written to disk."""


class VerificationError(CalibrationError):
    """A verification check could not be carried out (no table in the depth, no board in the images)."""


class PoseGenerationError(CalibrationError):
    """Not enough reachable, collision-free poses with the board in view could be found."""
