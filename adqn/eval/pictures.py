"""Pictures of evaluation runs: each kept step's heightmaps with the executed action, their strip, and a
contact sheet per case (its first heightmap with every chosen action, the kept steps and the outcome)."""

from __future__ import annotations

import re
from collections.abc import Sequence
from pathlib import Path

import cv2
import numpy as np
from numpy.typing import NDArray

from adqn.actions import Action
from adqn.eval.runs import RunOutcome, StepLog
from adqn.perception.heightmap import Heightmaps
from adqn.sim.env import StepResult
from adqn.viz import FIX_COLOR, OK_COLOR, draw_actions, heightmap_image, write_png

SHEET_COLUMNS = 3  # step pictures per row of a contact sheet


def step_picture(
    heightmaps: Heightmaps, action: Action, result: StepResult, *, step: int
) -> NDArray[np.uint8]:
    """The heightmaps seen before a step, the executed action drawn on them, and its outcome below."""
    image = draw_actions(
        heightmap_image(heightmaps, scale=1), [action], resolution=heightmaps.spec.resolution, label=False
    )
    verdict = "ok" if result.success else "failed"
    if result.error:
        verdict = "simulator error" if result.error.startswith("simulator") else "not executable"
    if result.objects_lost:
        verdict += f", {result.objects_lost} lost"
    caption = np.full((18, image.shape[1], 3), 255, np.uint8)
    text = f"{step}: {action.primitive.value} {verdict}"
    cv2.putText(caption, text, (4, 13), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (0, 0, 0), 1, cv2.LINE_AA)
    return np.concatenate([image, caption], axis=0)


def image_strip(outcomes: Sequence[RunOutcome], path: Path) -> Path | None:
    """One row per run that kept pictures: its name, then the heightmaps of its first steps."""
    rows = [_labelled(_run_label(o), _side_by_side(o.frames)) for o in outcomes if o.frames]
    if not rows:
        return None
    return write_png(path, _stacked(rows))


def contact_sheets(outcomes: Sequence[RunOutcome], folder: Path) -> list[Path]:
    """A contact sheet per case with kept pictures, ``folder/SUITE-METHOD-CASE.png``; the paths written.

    A sheet has the run's name and outcome on top, the first heightmap with every action the run chose
    (numbered by step, green where it succeeded, red where not), then the pictures of its first steps,
    ``SHEET_COLUMNS`` to a row.
    """
    written = []
    for o in outcomes:
        if not o.frames:
            continue
        overview = chosen_actions(o.frames[0], o.steps)
        pictures = [overview, *o.frames]
        rows = [
            _side_by_side(pictures[i : i + SHEET_COLUMNS]) for i in range(0, len(pictures), SHEET_COLUMNS)
        ]
        ends = f"ended {o.end}" + (f" ({o.error})" if o.error else "")
        sheet = _labelled(f"{_run_label(o)} | {len(o.steps)} actions, {ends}", _stacked(rows, gap=4))
        name = "-".join(_file_part(part) for part in (o.suite, o.method, o.record.case))
        written.append(write_png(folder / f"{name}.png", sheet))
    return written


def pictures_markdown(out: Path, strip: Path | None, sheets: Sequence[Path]) -> list[str]:
    """The report's links to the image strip and the per-case contact sheets (none: no section)."""
    if strip is None and not sheets:
        return []
    lines = ["## Pictures", ""]
    if strip is not None:
        lines += [f"First steps of the runs that kept pictures: ![strip]({strip.relative_to(out)})", ""]
    lines += ["Contact sheets (first heightmap with every chosen action, the first steps, the outcome):", ""]
    lines += [f"- [{sheet.stem}]({sheet.relative_to(out).as_posix()})" for sheet in sheets]
    return [*lines, ""]


def chosen_actions(first: NDArray[np.uint8], steps: Sequence[StepLog]) -> NDArray[np.uint8]:
    """The first step's picture with every chosen action's pixel marked and numbered by step (green
    where it succeeded, red where not) on the colour heightmap at its left."""
    image = np.ascontiguousarray(first.copy())
    for number, step in enumerate(steps, start=1):
        row, col = step.pixel
        if not (0 <= row < image.shape[0] and 0 <= col < image.shape[1]):
            continue
        colour = OK_COLOR if step.success else FIX_COLOR
        cv2.circle(image, (col, row), 6, colour, 2)
        cv2.putText(image, str(number), (col + 8, row - 5), cv2.FONT_HERSHEY_SIMPLEX, 0.35, colour, 1)
    return image


def _run_label(o: RunOutcome) -> str:
    return f"{o.method} | {o.record.case} | run {o.record.run} | picked {o.record.picks}/{o.record.objects}"


def _file_part(text: str) -> str:
    """``text`` with anything but letters, digits, dots, dashes and underscores as ``_`` (file names)."""
    return re.sub(r"[^A-Za-z0-9._-]+", "_", text)


def _side_by_side(frames: Sequence[NDArray[np.uint8]]) -> NDArray[np.uint8]:
    """Pictures left to right with a white gap after each (heights padded to the tallest)."""
    height = max(f.shape[0] for f in frames)
    padded = [np.pad(f, ((0, height - f.shape[0]), (0, 4), (0, 0)), constant_values=255) for f in frames]
    return np.concatenate(padded, axis=1)


def _labelled(label: str, image: NDArray[np.uint8]) -> NDArray[np.uint8]:
    """``image`` under a white band holding ``label``."""
    band = np.full((22, image.shape[1], 3), 255, np.uint8)
    cv2.putText(band, label, (4, 16), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (0, 0, 0), 1, cv2.LINE_AA)
    return np.concatenate([band, image], axis=0)


def _stacked(rows: Sequence[NDArray[np.uint8]], *, gap: int = 6) -> NDArray[np.uint8]:
    """Rows top to bottom, padded white to the widest, a white gap below each."""
    width = max(r.shape[1] for r in rows)
    padded: list[NDArray[np.uint8]] = [
        np.pad(r, ((0, gap), (0, width - r.shape[1]), (0, 0)), constant_values=255) for r in rows
    ]
    return np.concatenate(padded, axis=0)
