"""What a calibration must reach to PASS.

Kept free of numpy, OpenCV and pydantic: the CLI's parser reads the defaults for ``--help``, and a usage
error must answer before anything heavy is imported.
"""

from __future__ import annotations

from dataclasses import dataclass, fields


@dataclass(frozen=True)
class Thresholds:
    """Upper bounds on a calibration's figures; PASS needs every one.

    Attributes:
        max_rms_px: reprojection RMS over the used views, px.
        max_translation_mm: mount translation error (or its 95 % bootstrap radius on a real cell), mm.
        max_rotation_deg: mount rotation error (or its 95 % bootstrap radius on a real cell), deg.
    """

    max_rms_px: float = 1.0
    max_translation_mm: float = 2.0
    max_rotation_deg: float = 0.5

    def __post_init__(self) -> None:
        for field in fields(self):
            value = getattr(self, field.name)
            if not value > 0:
                raise ValueError(f"threshold {field.name} must be positive, got {value}")
