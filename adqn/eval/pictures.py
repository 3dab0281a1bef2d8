"""Pictures of evaluation runs: each kept step's heightmaps with the executed action, and their strip."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import cv2
import numpy as np
from numpy.typing import NDArray

from adqn.actions import Action
from adqn.eval.runs import RunOutcome
from adqn.perception.heightmap import Heightmaps
from adqn.sim.env import StepResult
from adqn.viz import draw_actions, heightmap_image, write_png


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
    rows = []
    for o in outcomes:
        if not o.frames:
            continue
        label = (
            f"{o.method} | {o.record.case} | run {o.record.run} | picked {o.record.picks}/{o.record.objects}"
        )
        frames = np.concatenate(
            [np.pad(f, ((0, 0), (0, 4), (0, 0)), constant_values=255) for f in o.frames], axis=1
        )
        band = np.full((22, frames.shape[1], 3), 255, np.uint8)
        cv2.putText(band, label, (4, 16), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (0, 0, 0), 1, cv2.LINE_AA)
        rows.append(np.concatenate([band, frames], axis=0))
    if not rows:
        return None
    width = max(r.shape[1] for r in rows)
    padded: list[NDArray[np.uint8]] = [
        np.pad(r, ((0, 6), (0, width - r.shape[1]), (0, 0)), constant_values=255) for r in rows
    ]
    return write_png(path, np.concatenate(padded, axis=0))
