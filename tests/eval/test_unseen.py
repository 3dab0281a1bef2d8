"""The unseen-shape suite: committed, rebuilt the same from its seeds, only unseen-range shapes, selectable
as ``adqn eval --suite unseen``, and a scripted agent runs one of its cases end to end."""

from __future__ import annotations

import argparse
import csv
import json
import shutil
from collections.abc import Iterator
from pathlib import Path

import pytest

from adqn.cli.eval import _load_cases
from adqn.cli.main import main
from adqn.eval.build_unseen import PLAN, build_unseen_case, unseen_families
from adqn.eval.cases import CASES_DIR, UNSEEN_CASES_DIR, load_cases, read_index
from adqn.perception.grid import HeightmapSpec
from adqn.sim.env import SimEnv
from adqn.sim.families import FAMILIES
from adqn.sim.scene import Scene
from hardware.config import CellConfig


@pytest.fixture(scope="module")
def env() -> Iterator[SimEnv]:
    config = CellConfig()
    sim = SimEnv(config, HeightmapSpec.from_workspace(config.workspace), split="test", seed=0)
    yield sim
    sim.close()


def test_the_committed_suite_holds_16_clutter_cases_of_every_family_in_its_unseen_ranges() -> None:
    index = read_index(UNSEEN_CASES_DIR)
    assert index.split == "test" and index.generator == "python -m adqn.eval.build_unseen"
    assert len(index.cases) >= 16 and [e.objects for e in index.cases] == list(PLAN)
    assert {e.kind for e in index.cases} == {"clutter"}
    cases = load_cases(UNSEEN_CASES_DIR)  # every file valid, a test scene, fits the jaws
    seen = set()
    for case in cases:
        families = unseen_families(case.scene)  # refuses any object outside the unseen ranges
        assert case.scene.metadata["families"] == ",".join(families)
        seen |= set(families)
    assert seen == {family.name for family in FAMILIES}
    assert not {e.name for e in index.cases} & {e.name for e in read_index(CASES_DIR).cases}


def test_the_builder_rebuilds_a_committed_case_from_its_seed(env: SimEnv) -> None:
    entry = read_index(UNSEEN_CASES_DIR).cases[3]
    built, scene = build_unseen_case(env, 3, entry.objects)
    assert built == entry
    assert scene == Scene.load(UNSEEN_CASES_DIR / entry.file)


def test_suite_unseen_selects_the_committed_cases_under_its_own_name() -> None:
    args = argparse.Namespace(suite="unseen", vpg_only=False, quick=True, cases=None, vpg_cases=None)
    cases = _load_cases(args, CellConfig())
    assert [c.name for c in cases] == [e.name for e in read_index(UNSEEN_CASES_DIR).cases[:4]]
    assert {c.suite for c in cases} == {"unseen"}


@pytest.mark.slow
def test_the_heuristic_runs_one_unseen_case_end_to_end(tmp_path: Path) -> None:
    index = read_index(UNSEEN_CASES_DIR)
    entry = next(e for e in index.cases if e.objects == min(PLAN))
    folder = tmp_path / "one"
    folder.mkdir()
    shutil.copy(UNSEEN_CASES_DIR / entry.file, folder / entry.file)
    one = index.model_copy(update={"cases": (entry,), "total_objects": entry.objects})
    (folder / "index.json").write_text(one.model_dump_json(indent=2))
    out = tmp_path / "ev"
    argv = ["eval", "--cases", str(folder), "--method", "heuristic", "--runs", "1", "--workers", "1"]
    assert main([*argv, "--timing-repeats", "0", "--no-progress", "--out", str(out)]) == 0
    runs = [json.loads(line) for line in (out / "runs.jsonl").read_text().splitlines()]
    assert len(runs) == 1 and runs[0]["case"] == entry.name
    assert 1 <= runs[0]["actions"] <= 2 * entry.objects
    # Which object each grasp picked, and the objects' families: the report counts success per family.
    families = unseen_families(load_cases(folder)[0].scene)
    assert runs[0]["object_families"] == families
    picked = [s["picked_object"] for s in runs[0]["steps"] if s["picked_object"] is not None]
    assert len(picked) == len(set(picked)) == runs[0]["picks"]
    assert all(s["picked_object"] is None for s in runs[0]["steps"] if not s["success"])
    with (out / "families.csv").open() as handle:
        rows = list(csv.DictReader(handle))
    assert sum(int(r["objects"]) for r in rows) == entry.objects
    assert sum(int(r["picked"]) for r in rows) == runs[0]["picks"]
    assert {r["family"] for r in rows} == set(families)
    assert "## Success by shape family" in (out / "report.md").read_text()
