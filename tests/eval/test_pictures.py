"""Evaluation pictures on real runs: per-case contact sheets and the report's links to every picture."""

from __future__ import annotations

import re
from pathlib import Path

import cv2
import numpy as np
import pytest

from adqn.agents import HeuristicAgent
from adqn.eval.cases import EvalCase
from adqn.eval.pictures import SHEET_COLUMNS, chosen_actions, contact_sheets
from adqn.eval.protocol import run_episode
from adqn.eval.report import write_report
from adqn.eval.runs import RunOutcome
from adqn.perception.grid import HeightmapSpec
from adqn.sim.env import SimEnv
from adqn.sim.objects import ObjectSpec
from adqn.sim.scene import Scene, SceneObject
from adqn.viz import FIX_COLOR, OK_COLOR
from hardware.config import CellConfig

SPEC = HeightmapSpec()
KEPT = 2  # step pictures kept per run


def _case(name: str, places: list[tuple[float, float]]) -> EvalCase:
    box = ObjectSpec(kind="box", dimensions=(0.04, 0.03, 0.04), mass=0.05)
    objects = tuple(
        SceneObject(spec=box, position=(x, y, 0.02), quat_xyzw=(0.0, 0.0, 0.0, 1.0)) for x, y in places
    )
    return EvalCase(name, Scene(name=name, split="test", objects=objects), len(objects), 4, "paper")


@pytest.fixture(scope="module")
def outcomes() -> list[RunOutcome]:
    env = SimEnv(CellConfig(), SPEC, split="test", carry_to_bin=True)
    try:
        runs = []
        for case in (_case("two boxes", [(0.50, -0.08), (0.65, 0.08)]), _case("one", [(0.58, 0.0)])):
            outcome = run_episode(env, HeuristicAgent(), case, frames=KEPT)
            outcome.method = "heuristic"
            runs.append(outcome)
        return runs
    finally:
        env.close()


def test_a_contact_sheet_per_case_shows_the_first_heightmap_the_chosen_actions_and_the_outcome(
    outcomes: list[RunOutcome], tmp_path: Path
) -> None:
    sheets = contact_sheets(outcomes, tmp_path / "sheets")
    assert [p.name for p in sheets] == ["paper-heuristic-two_boxes.png", "paper-heuristic-one.png"]
    for outcome, path in zip(outcomes, sheets, strict=True):
        assert outcome.steps and len(outcome.frames) == min(KEPT, len(outcome.steps))
        sheet = cv2.cvtColor(cv2.imread(str(path)), cv2.COLOR_BGR2RGB)
        first = outcome.frames[0]
        panels = 1 + len(outcome.frames)  # the chosen actions on the first heightmap, then each step
        columns = min(panels, SHEET_COLUMNS)
        assert sheet.shape[1] == columns * (first.shape[1] + 4)
        overview = chosen_actions(first, outcome.steps)
        # The sheet's first panel (under the label band) is the overview, the next the first step itself.
        assert np.array_equal(sheet[22 : 22 + first.shape[0], : first.shape[1]], overview)
        right = first.shape[1] + 4
        assert np.array_equal(sheet[22 : 22 + first.shape[0], right : right + first.shape[1]], first)
        for step in outcome.steps:  # a ring at each chosen pixel, green if the step succeeded, red if not
            row, col = step.pixel
            colour = np.array(OK_COLOR if step.success else FIX_COLOR, np.uint8)
            ring = overview[max(row - 7, 0) : row + 8, max(col - 7, 0) : col + 8]
            assert (ring == colour).all(axis=-1).any(), step


def test_the_report_links_its_charts_strip_and_sheets_and_every_link_resolves(
    outcomes: list[RunOutcome], tmp_path: Path
) -> None:
    out = tmp_path / "out"
    written = write_report(outcomes, out, info={})
    report = (out / "report.md").read_text()
    links = re.findall(r"\]\(([^)]+)\)", report)
    assert "methods.png" in links and "strip.png" in links
    assert [link for link in links if link.startswith("sheets/")] == [
        "sheets/paper-heuristic-two_boxes.png",
        "sheets/paper-heuristic-one.png",
    ]
    for link in links:
        assert (out / link).is_file() and (out / link) in written, link
