"""Benchmark cases: the 30 committed test scenes of the paper's protocol and VPG's 11 hard cases.

The committed cases live in ``cases/`` beside this module, listed by ``cases/index.json`` (written by
``python -m adqn.eval.build_cases``); VPG's eleven case files ship unchanged in ``vpg_cases/`` (with their
licence). Loading checks everything a run relies on before any run starts:
every file is there and valid, each scene holds the objects the index says, and only test objects
(random URDFs 900-999 or procedural blocks of a "test" scene) appear.
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError

from adqn.perception.grid import HeightmapSpec
from adqn.sim.objects import TEST_IDS, SceneError, spec_extents
from adqn.sim.scene import Scene
from hardware.config import Workspace

CASES_DIR = Path(__file__).parent / "cases"
VPG_CASES_DIR = Path(__file__).parent / "vpg_cases"
# Packed tray scenes where shifting matters (``python -m adqn.eval.build_packed``).
PACKED_CASES_DIR = Path(__file__).parent / "packed_cases"
# Clutter of shape families outside their training ranges (``python -m adqn.eval.build_unseen``).
UNSEEN_CASES_DIR = Path(__file__).parent / "unseen_cases"
# Training-split cases, paper-style and packed, for choosing checkpoints; the test suites never are.
VALIDATION_CASES_DIR = Path(__file__).parent / "validation_cases"
INDEX_FILE = "index.json"
PAPER_CASES = 30
PAPER_OBJECTS = 147
GRIPPER_OPENING = 0.085  # m: the 2F-85's stroke
# The fixed subset of ``--quick``: two clutter cases, one adhesive row, one stack.
QUICK_CASES = ("case-00-clutter", "case-01-adhesive", "case-02-stack", "case-03-clutter")
QUICK_VPG_CASES = ("vpg-test-10-obj-00", "vpg-test-10-obj-05")

Suite = Literal["paper", "vpg", "packed", "unseen"]


class CaseError(ValueError):
    """A benchmark case (or its index) is missing or wrong; the message names the file and the fix."""


class CaseEntry(BaseModel):
    """One line of the case index."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    name: str
    file: str
    kind: Literal["clutter", "adhesive", "stack", "packed"]
    objects: int = Field(ge=1)
    seed: int
    attempts: int = Field(default=1, ge=1, description="seeds tried until this one passed the checks")
    graspable_at_start: int | None = Field(
        default=None, ge=0, description="objects admitting a collision-free top-down grasp in the start pose"
    )


class CaseIndex(BaseModel):
    """``cases/index.json``: which scene files make up the benchmark and how they were made."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    format_version: Literal[1] = 1
    generator: str
    split: Literal["test", "train"] = Field(default="test", description="train: the validation cases")
    total_objects: int
    cases: tuple[CaseEntry, ...]


@dataclass(frozen=True)
class EvalCase:
    """One test case ready to run.

    Attributes:
        name: the case's name (file stem).
        scene: objects and poses.
        objects: m, the objects to pick.
        action_limit: the most actions one run may take.
        suite: "paper" (2 x m actions) or "vpg" (3 x N actions, stopped after 10 failures in a row).
    """

    name: str
    scene: Scene
    objects: int
    action_limit: int
    suite: Suite = "paper"


def read_index(folder: Path = CASES_DIR) -> CaseIndex:
    """Read and validate ``index.json`` of a case folder.

    Raises:
        CaseError: if the index is missing, not JSON, or malformed.
    """
    path = Path(folder) / INDEX_FILE
    if not path.is_file():
        raise CaseError(f"no case index {path}: build the cases with `python -m adqn.eval.build_cases`")
    try:
        index = CaseIndex.model_validate(json.loads(path.read_text()))
    except json.JSONDecodeError as err:
        raise CaseError(
            f"{path}: not valid JSON at line {err.lineno}, column {err.colno}: {err.msg}"
        ) from err
    except ValidationError as err:
        problems = "; ".join(f"{'.'.join(map(str, e['loc']))}: {e['msg']}" for e in err.errors())
        raise CaseError(f"{path}: invalid case index: {problems}") from err
    counted = sum(entry.objects for entry in index.cases)
    if counted != index.total_objects:
        raise CaseError(
            f"{path}: the cases hold {counted} objects but total_objects says {index.total_objects}"
        )
    return index


def load_cases(
    folder: Path = CASES_DIR, *, names: Sequence[str] | None = None, limit_factor: float = 2.0
) -> list[EvalCase]:
    """The benchmark cases of a folder (all, or those named), each checked against the index.

    Args:
        folder: a folder with ``index.json`` and the scene files it lists.
        names: case names to keep, in index order; None keeps all.
        limit_factor: a run may take ``limit_factor x m`` actions (the paper: 2).

    Raises:
        CaseError: for a missing or malformed file, a count that disagrees with the index, a scene that is
            not a test scene or holds a training object, or an unknown name.
    """
    index = read_index(folder)
    entries = list(index.cases)
    if names is not None:
        known = {entry.name for entry in entries}
        unknown = [name for name in names if name not in known]
        if unknown:
            raise CaseError(f"unknown case(s) {unknown} in {folder}; known: {sorted(known)}")
        entries = [entry for entry in entries if entry.name in names]
    cases = []
    for entry in entries:
        path = Path(folder) / entry.file
        try:
            scene = Scene.load(path)
        except SceneError as err:
            raise CaseError(f"case {entry.name}: {err}") from err
        if len(scene.objects) != entry.objects:
            raise CaseError(
                f"{path} holds {len(scene.objects)} objects but the index says {entry.objects}: "
                "rebuild the cases with `python -m adqn.eval.build_cases`"
            )
        if index.split == "test":
            check_test_scene(scene, origin=str(path))
        elif scene.split != "train":  # a validation case must never show a test object
            raise CaseError(f"{path}: split is {scene.split!r} in a folder of training-split cases")
        cases.append(_case(entry.name, scene, limit_factor, "paper"))
    return cases


def load_vpg_cases(folder: Path = VPG_CASES_DIR, *, names: Sequence[str] | None = None) -> list[EvalCase]:
    """VPG's hard cases (``test-10-obj-NN.txt``) through the importer, 3 x N actions per run.

    VPG ends a run after N successful grasps or once the scene has not changed for long; a fixed
    limit of 3 x N actions keeps runs finite while leaving room for VPG's "10 failures in a row" rule,
    which decides completion.

    Raises:
        CaseError: if the folder holds no case files, a file is malformed, or a name is unknown.
    """
    from adqn.sim.vpg_import import import_vpg_cases

    try:
        scenes = import_vpg_cases(folder)
    except SceneError as err:
        raise CaseError(str(err)) from err
    if names is not None:
        unknown = sorted(set(names) - {s.name for s in scenes})
        if unknown:
            raise CaseError(f"unknown VPG case(s) {unknown} in {folder}")
        scenes = [s for s in scenes if s.name in names]
    for scene in scenes:
        check_test_scene(scene, origin=scene.name)
    return [_case(scene.name, scene, 3.0, "vpg") for scene in scenes]


def _case(name: str, scene: Scene, limit_factor: float, suite: Suite) -> EvalCase:
    m = len(scene.objects)
    if m == 0:
        raise CaseError(f"case {name} holds no objects")
    return EvalCase(name, scene, m, max(1, math.ceil(limit_factor * m)), suite)


def check_test_scene(scene: Scene, *, origin: str) -> None:
    """Refuse a scene that could leak training objects into the test or cannot be grasped.

    Raises:
        CaseError: if the scene is not a "test" scene, holds a training URDF (ids below 900), or an
            object too wide for the gripper in every resting pose.
    """
    if scene.split != "test":
        raise CaseError(f"{origin}: split is {scene.split!r}; benchmark cases must be test scenes")
    for i, obj in enumerate(scene.objects):
        if obj.spec.kind == "urdf" and not obj.spec.file and obj.spec.urdf_id not in TEST_IDS:
            raise CaseError(f"{origin}: object {i} is training URDF {obj.spec.source}; test ids are 900-999")
        # The middle side bounds the narrower horizontal side in any resting pose.
        middle = sorted(spec_extents(obj.spec))[1]
        if middle > GRIPPER_OPENING:
            raise CaseError(f"{origin}: object {i} is {middle * 1000:.0f} mm wide in every pose, over 85 mm")


def check_workspace(cases: Sequence[EvalCase], workspace: Workspace, *, table_height: float) -> None:
    """Every case must lie on the cell's table and workspace.

    Raises:
        CaseError: naming the first case whose workspace or table height differs.
    """
    for case in cases:
        if case.scene.workspace != workspace or not math.isclose(case.scene.table_height, table_height):
            raise CaseError(
                f"case {case.name} was made for workspace {case.scene.workspace.model_dump()} at table "
                f"height {case.scene.table_height}, but the cell has {workspace.model_dump()} "
                f"at {table_height}"
            )


def check_heightmap_spec(spec: HeightmapSpec, cases: Sequence[EvalCase], *, what: str) -> None:
    """A model's heightmap grid must cover exactly the cases' workspace footprint at their table height.

    Raises:
        CaseError: naming the model, its grid and the cases' workspace.
    """
    for case in cases:
        ws = case.scene.workspace
        ours = (spec.x_min, spec.x_max, spec.y_min, spec.y_max, spec.table_height)
        theirs = (ws.x_min, ws.x_max, ws.y_min, ws.y_max, case.scene.table_height)
        if not all(math.isclose(a, b, abs_tol=1e-9) for a, b in zip(ours, theirs, strict=True)):
            raise CaseError(
                f"{what} was trained on heightmaps of x [{spec.x_min}, {spec.x_max}], y [{spec.y_min}, "
                f"{spec.y_max}], table {spec.table_height} m, but case {case.name} uses x [{ws.x_min}, "
                f"{ws.x_max}], y [{ws.y_min}, {ws.y_max}], table {case.scene.table_height} m: evaluate it on "
                "cases made for its workspace"
            )
