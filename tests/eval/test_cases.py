"""The committed benchmark cases: 30 test scenes, 147 unseen objects, refused when broken."""

from __future__ import annotations

import json
import shutil
from collections import Counter
from pathlib import Path

import numpy as np
import pytest

from adqn.eval.build_cases import PLAN, case_name
from adqn.eval.cases import (
    CASES_DIR,
    PAPER_CASES,
    PAPER_OBJECTS,
    QUICK_CASES,
    CaseError,
    check_heightmap_spec,
    load_cases,
    load_vpg_cases,
    read_index,
)
from adqn.perception.grid import HeightmapSpec
from adqn.sim.arrangements import make_scene
from adqn.sim.objects import TEST_IDS
from adqn.sim.scene import Scene


def test_thirty_committed_cases_hold_147_test_objects() -> None:
    cases = load_cases()
    assert len(cases) == PAPER_CASES
    assert sum(c.objects for c in cases) == PAPER_OBJECTS
    assert all(c.action_limit == 2 * c.objects for c in cases)
    assert all(3 <= c.objects <= 7 for c in cases)
    kinds = Counter(str(c.scene.metadata["kind"]) for c in cases)
    assert kinds == {"clutter": 10, "adhesive": 10, "stack": 10}
    for case in cases:
        assert case.scene.split == "test"
        for obj in case.scene.objects:
            # Only unseen objects: test-split URDFs or procedural blocks generated for this test scene.
            assert obj.spec.kind in ("urdf", "box", "cylinder", "prism", "arch"), obj.spec.kind
            if obj.spec.kind == "urdf":
                assert obj.spec.urdf_id in TEST_IDS


def test_every_file_in_the_case_folder_is_listed_and_seeds_are_recorded() -> None:
    index = read_index()
    files = {p.name for p in CASES_DIR.glob("*.json")} - {"index.json"}
    assert files == {entry.file for entry in index.cases}
    assert len({entry.seed for entry in index.cases}) == PAPER_CASES
    assert [(e.kind, e.objects) for e in index.cases] == list(PLAN)
    assert set(QUICK_CASES) <= {e.name for e in index.cases}


def test_a_case_is_rebuilt_from_its_recorded_seed() -> None:
    index = read_index()
    position, entry = next((i, e) for i, e in enumerate(index.cases) if e.kind == "stack" and e.objects == 3)
    assert entry.name == case_name(position, entry.kind)
    committed = Scene.load(CASES_DIR / entry.file)
    rebuilt = make_scene(entry.kind, entry.objects, entry.seed, "test", committed.workspace, library="urdf")
    assert [o.spec for o in rebuilt.objects] == [o.spec for o in committed.objects]
    moved = [
        np.linalg.norm(np.subtract(a.position, b.position))
        for a, b in zip(rebuilt.objects, committed.objects, strict=True)
    ]
    assert max(moved) < 0.005, (
        f"{entry.name} no longer rebuilds from seed {entry.seed}: objects moved {moved}"
    )


@pytest.fixture
def case_copy(tmp_path: Path) -> Path:
    """A copy of the committed cases to break."""
    folder = tmp_path / "cases"
    shutil.copytree(CASES_DIR, folder)
    return folder


def test_missing_case_file_is_named(case_copy: Path) -> None:
    (case_copy / "case-05-stack.json").unlink()
    with pytest.raises(CaseError, match=r"case-05-stack.*not found"):
        load_cases(case_copy)


def test_malformed_case_file_names_line_and_column(case_copy: Path) -> None:
    path = case_copy / "case-01-adhesive.json"
    path.write_text(path.read_text().replace('"objects": [', '"objects": [,', 1))
    with pytest.raises(CaseError, match=r"case-01-adhesive.json: not valid JSON at line \d+, column \d+"):
        load_cases(case_copy)


def test_case_with_a_training_object_is_refused(case_copy: Path) -> None:
    index = read_index(case_copy)
    entry = next(e for e in index.cases if e.kind == "clutter")
    path = case_copy / entry.file
    data = json.loads(path.read_text())
    urdf = next(o for o in data["objects"] if o["spec"]["kind"] == "urdf")
    urdf["spec"]["source"] = "042"
    path.write_text(json.dumps(data))
    with pytest.raises(CaseError, match="training URDF 042"):
        load_cases(case_copy)


def test_case_count_must_match_the_index(case_copy: Path) -> None:
    path = case_copy / "case-02-stack.json"
    data = json.loads(path.read_text())
    data["objects"] = data["objects"][:-1]
    path.write_text(json.dumps(data))
    with pytest.raises(CaseError, match="holds 3 objects but the index says 4"):
        load_cases(case_copy)


def test_train_scene_is_refused_and_missing_index_explains_the_fix(case_copy: Path, tmp_path: Path) -> None:
    path = case_copy / "case-02-stack.json"
    path.write_text(path.read_text().replace('"split": "test"', '"split": "train"'))
    with pytest.raises(CaseError, match="must be test scenes"):
        load_cases(case_copy)
    with pytest.raises(CaseError, match=r"python -m adqn\.eval\.build_cases"):
        load_cases(tmp_path / "nowhere")
    with pytest.raises(CaseError, match="unknown case"):
        load_cases(names=["case-99-nothing"])


def test_model_grid_must_cover_the_cases_workspace() -> None:
    cases = load_cases(names=QUICK_CASES[:1])
    check_heightmap_spec(HeightmapSpec(), cases, what="model a")  # the default grid fits
    shifted = HeightmapSpec(x_min=0.30, x_max=0.748)
    with pytest.raises(CaseError, match=r"model b was trained on heightmaps of x \[0.3, 0.748\]"):
        check_heightmap_spec(shifted, cases, what="model b")


def test_vpg_cases_run_with_three_times_n_actions(tmp_path: Path) -> None:
    # Two cases in VPG's format: three blocks in the workspace, one parked far below the table.
    lines = [
        "4.obj 1 0 0 -0.50 0.00 0.025 0 0 0",
        "1.obj 0 1 0 -0.40 0.10 0.025 0 0 0.5",
        "7.obj 0 0 1 -0.60 -0.10 0.0125 0 0 0",
        "8.obj 0 0 1 -0.50 0.00 -200.0 0 0 0",
    ]
    (tmp_path / "test-10-obj-00.txt").write_text("\n".join(lines) + "\n")
    (tmp_path / "test-10-obj-01.txt").write_text("\n".join(lines[:2]) + "\n")
    cases = load_vpg_cases(tmp_path)
    assert [(c.name, c.objects, c.action_limit, c.suite) for c in cases] == [
        ("vpg-test-10-obj-00", 3, 9, "vpg"),
        ("vpg-test-10-obj-01", 2, 6, "vpg"),
    ]
    (tmp_path / "test-10-obj-02.txt").write_text("4.obj 1 0 0 -0.50\n")
    with pytest.raises(CaseError, match=r"test-10-obj-02.txt:1: expected"):
        load_vpg_cases(tmp_path)
