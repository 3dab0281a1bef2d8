"""Case folders from a user's own objects (``adqn sim cases``), ready for ``adqn eval --cases DIR``.

The folder holds everything a run needs and can be moved as one::

    DIR/index.json             the case index (adqn.eval.cases.CaseIndex): name, file, kind, objects,
                               seed, attempts of every case; split "test"
    DIR/case-00-clutter.json   one scene per case: objects with their settled poses (centre of mass)
    DIR/objects/NAME/...       a copy of each object file (a URDF with the meshes it names, or a mesh),
                               named by the scenes relative to the folder and pinned by sha256

Each case is settled in the simulator, holds exactly the objects asked for, passes the gripper check
(every object fits the 85 mm jaws in some pose) and is graspable in principle (the heuristic agent picks
one object within m grasps); seeds are tried in order until one passes, and the seed is recorded.
"""

from __future__ import annotations

import json
import shutil
from collections.abc import Sequence
from pathlib import Path

from adqn.eval.build_cases import MAX_ATTEMPTS, heuristic_picks_one
from adqn.eval.cases import INDEX_FILE, CaseEntry, CaseError, CaseIndex, check_test_scene
from adqn.perception.grid import HeightmapSpec
from adqn.sim.arrangements import SceneKind, make_scene
from adqn.sim.env import SimEnv
from adqn.sim.object_files import referenced_files
from adqn.sim.objects import ObjectSpec
from adqn.sim.scene import Scene, SceneObject
from hardware.config import CellConfig

OBJECTS_DIR = "objects"
MESH_SUFFIXES = (".obj",)
USER_SEED_BASE = 50_000  # apart from the committed cases' seeds


def object_files(sources: Sequence[Path]) -> list[Path]:
    """The object files named: files as given; in a folder its URDFs, or its meshes if it has no URDF.

    Raises:
        CaseError: for a path that does not exist, a file that is neither a URDF nor a mesh, or no files.
    """
    found: list[Path] = []
    for source in sources:
        if source.is_dir():
            urdfs = sorted(source.rglob("*.urdf"))
            found += urdfs or sorted(p for p in source.rglob("*") if p.suffix.lower() in MESH_SUFFIXES)
        elif source.is_file() and source.suffix.lower() in (".urdf", *MESH_SUFFIXES):
            found.append(source)
        else:
            raise CaseError(f"{source}: not a folder, a .urdf or a mesh ({', '.join(MESH_SUFFIXES)}) file")
    if not found:
        raise CaseError(f"no .urdf or mesh files in {', '.join(map(str, sources))}")
    return [path.resolve() for path in found]


def copy_objects(files: Sequence[Path], out: Path) -> list[Path]:
    """Copy each object file (with the meshes a URDF names) to ``out/objects/NAME/``; the copies' paths.

    Raises:
        CaseError: if a URDF names a mesh outside its own folder (it could not be copied beside it).
    """
    copies = []
    for index, path in enumerate(files):
        target = out / OBJECTS_DIR / f"{index:02d}-{path.stem}"
        parts = referenced_files(path) if path.suffix.lower() == ".urdf" else []
        for part in parts:
            if not part.resolve().is_relative_to(path.parent.resolve()):
                raise CaseError(f"{path} names {part}, outside its folder: keep the meshes beside the URDF")
        for part in [path, *parts]:
            copy = target / part.resolve().relative_to(path.parent.resolve())
            copy.parent.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(part, copy)
        copies.append(target / path.name)
    return copies


def object_specs(files: Sequence[Path], *, scale: float = 1.0) -> list[ObjectSpec]:
    """Specs of the files at ``scale``, each checked to fit the gripper.

    Raises:
        CaseError: naming the file too wide for the jaws in every pose (and a scale that would fit).
    """
    specs = []
    for path in files:
        kind = "urdf" if path.suffix.lower() == ".urdf" else "mesh"
        spec = ObjectSpec.model_validate({kind: str(path), "scale": scale})
        alone = SceneObject(spec=spec, position=(0.5, 0.0, 0.05), quat_xyzw=(0.0, 0.0, 0.0, 1.0))
        try:
            check_test_scene(Scene(name=path.name, split="test", objects=(alone,)), origin=str(path))
        except CaseError as err:
            raise CaseError(f"{err}; give a smaller --scale") from err
        specs.append(spec)
    return specs


def build_object_cases(
    sources: Sequence[Path],
    out: Path,
    *,
    kind: SceneKind,
    cases: int,
    objects: int,
    scale: float = 1.0,
    seed: int = USER_SEED_BASE,
    command: str = "adqn sim cases",
) -> CaseIndex:
    """Build ``cases`` checked cases of ``objects`` objects each from the files, into ``out``.

    Raises:
        CaseError: for bad object files, or a case for which no seed passes within ``MAX_ATTEMPTS``.
    """
    if cases < 1 or not 1 <= objects <= 30:
        raise CaseError(f"--n must be at least 1 and --per-case 1 to 30, got {cases} and {objects}")
    out.mkdir(parents=True, exist_ok=True)
    pool = object_specs(copy_objects(object_files(sources), out.resolve()), scale=scale)
    config = CellConfig()
    env = SimEnv(config, HeightmapSpec.from_workspace(config.workspace), split="test", seed=0)
    entries = []
    try:
        for index in range(cases):
            entry, scene = _build_case(env, index, kind, objects, pool, seed=seed + 1000 * index)
            scene.save(out / entry.file)
            entries.append(entry)
    finally:
        env.close()
    case_index = CaseIndex(generator=command, total_objects=objects * cases, cases=tuple(entries))
    (out / INDEX_FILE).write_text(json.dumps(case_index.model_dump(mode="json"), indent=2) + "\n")
    return case_index


def _build_case(
    env: SimEnv, index: int, kind: SceneKind, objects: int, pool: Sequence[ObjectSpec], *, seed: int
) -> tuple[CaseEntry, Scene]:
    name = f"case-{index:02d}-{kind}"
    for attempt in range(MAX_ATTEMPTS):
        scene = make_scene(kind, objects, seed + attempt, "test", env.cell_config.workspace, pool=pool)
        if len(scene.objects) != objects:
            continue
        scene = scene.model_copy(update={"name": name, "metadata": {**scene.metadata, "case": name}})
        check_test_scene(scene, origin=name)
        if heuristic_picks_one(env, scene):
            entry = CaseEntry(
                name=name,
                file=f"{name}.json",
                kind=kind,
                objects=objects,
                seed=seed + attempt,
                attempts=attempt + 1,
            )
            return entry, scene
    raise CaseError(f"{name}: no seed in {MAX_ATTEMPTS} attempts gave {objects} settled, graspable objects")
