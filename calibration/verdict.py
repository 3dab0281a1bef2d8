"""PASS or FAIL for a calibration run, against stated thresholds, each figure with its uncertainty.

The accuracy of a mount is judged on the best evidence there is. In simulation the true mount is known:
the error against it must be within the thresholds (its 95 % radius is printed beside it). On a real
cell there is no ground truth: the 95 % radius itself must be within them (the error model's radius, or
where an estimated target-pose noise dominates it the wider of that and the bootstrap's: how far the
answer moves when the views are resampled; see ``uncertainty.MountConfidence``). Reprojection
RMS and the leave-one-out (held-out) change are judged on either, and every quality check of the solve
(:func:`calibration.result.quality_failures`) must pass.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any

from calibration.result import HandEyeResult
from calibration.thresholds import Thresholds
from calibration.uncertainty import deviation
from hardware.transforms import Matrix4


@dataclass(frozen=True)
class Figure:
    """One judged figure: its value, its uncertainty (or None) and its threshold."""

    name: str
    value: float
    threshold: float
    unit: str
    uncertainty: float | None = None
    basis: str = ""

    @property
    def passed(self) -> bool:
        """Whether the value is finite and within its threshold."""
        return math.isfinite(self.value) and self.value <= self.threshold

    def text(self) -> str:
        """E.g. ``translation error 0.10 +/- 0.20 mm (threshold 2.0 mm): PASS``."""
        digits = 2 if self.unit in ("mm", "px") else 3
        value = f"{self.value:.{digits}f}"
        if self.uncertainty is not None:
            value += f" +/- {self.uncertainty:.{digits}f}"
        basis = f" [{self.basis}]" if self.basis else ""
        verdict = "PASS" if self.passed else "FAIL"
        return f"{self.name} {value} {self.unit}{basis} (threshold {self.threshold:g} {self.unit}): {verdict}"


@dataclass(frozen=True)
class Verdict:
    """The judged figures and the solve's own failed checks (sentences that say what to do)."""

    figures: tuple[Figure, ...]
    failures: tuple[str, ...]

    @property
    def passed(self) -> bool:
        """PASS: every figure within its threshold and every quality check passed."""
        return all(f.passed for f in self.figures) and not self.failures

    def lines(self) -> list[str]:
        """One line per figure, one per failed check, then ``verdict: PASS`` or ``verdict: FAIL``."""
        out = [f.text() for f in self.figures]
        out += [f"quality check failed: {failure}" for failure in self.failures]
        out.append(f"verdict: {'PASS' if self.passed else 'FAIL'}")
        return out

    def to_dict(self) -> dict[str, Any]:
        """Plain-JSON form (infinite values as None)."""
        figures = [
            {**asdict(f), "value": f.value if math.isfinite(f.value) else None, "passed": f.passed}
            for f in self.figures
        ]
        return {"passed": self.passed, "figures": figures, "quality_failures": list(self.failures)}


def judge(result: HandEyeResult, thresholds: Thresholds, *, true_mount: Matrix4 | None = None) -> Verdict:
    """PASS or FAIL of ``result`` under ``thresholds``.

    Args:
        result: the solved calibration (its ``limits`` give the leave-one-out thresholds).
        thresholds: reprojection, translation and rotation thresholds.
        true_mount: the mount the camera really has (simulation), or None (a real cell).

    Returns:
        The verdict, figure by figure.
    """
    ci = result.confidence
    level = f"{ci.level:.0%} interval" if ci is not None else "no bootstrap"
    ci_mm = ci.translation_mm if ci is not None else math.inf
    ci_deg = ci.rotation_deg if ci is not None else math.inf
    figures = []
    if result.rms_px is not None:  # a pose-pair calibration has no corners to reproject
        figures.append(Figure("reprojection RMS", result.rms_px, thresholds.max_rms_px, "px"))
    if true_mount is not None:
        error = deviation(result.X, true_mount)
        basis = f"vs the true mount, +/- the {level} radius"
        figures += [
            Figure(
                "translation error", error.translation_mm, thresholds.max_translation_mm, "mm", ci_mm, basis
            ),
            Figure("rotation error", error.rotation_deg, thresholds.max_rotation_deg, "deg", ci_deg, basis),
        ]
    else:
        basis = f"{level} radius: no ground truth on a real cell"
        figures += [
            Figure("translation uncertainty", ci_mm, thresholds.max_translation_mm, "mm", basis=basis),
            Figure("rotation uncertainty", ci_deg, thresholds.max_rotation_deg, "deg", basis=basis),
        ]
    loo, limits = result.leave_one_out, result.limits
    if loo is not None:
        basis = "largest change when one view is left out"
        figures += [
            Figure(
                "held-out translation",
                loo.max_translation_mm,
                limits.max_loo_translation_mm,
                "mm",
                basis=basis,
            ),
            Figure(
                "held-out rotation", loo.max_rotation_deg, limits.max_loo_rotation_deg, "deg", basis=basis
            ),
        ]
    return Verdict(figures=tuple(figures), failures=result.failures)
