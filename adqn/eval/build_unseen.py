"""Build the unseen-shape suite (``python -m adqn.eval.build_unseen``): clutter of shapes outside training.

Every object is one of the procedural shape families of :mod:`adqn.sim.families` (thin plates,
dominoes standing and lying, long bars, spheres, cylinders on their side, cups and open boxes) with
dimensions from the family's unseen ranges, which lie outside its training ranges in every dimension.
Case ``i`` tries the seeds ``UNSEEN_SEED_BASE + 1000 i + attempt`` and keeps the first clutter scene
that holds exactly the planned number of objects, passes the test-scene checks (every object fits the
85 mm jaws in some pose), holds only unseen-range family objects, and in which the heuristic agent picks
an object within m grasps. The seed, the attempts and each object's family go into the case files, so
every case can be rebuilt alone and the same command rebuilds the same suite.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from adqn.eval.build_cases import MAX_ATTEMPTS, heuristic_picks_one
from adqn.eval.cases import INDEX_FILE, UNSEEN_CASES_DIR, CaseEntry, CaseIndex, check_test_scene
from adqn.eval.families import scene_families
from adqn.perception.grid import HeightmapSpec
from adqn.sim.arrangements import make_scene
from adqn.sim.env import SimEnv
from adqn.sim.scene import Scene
from hardware.config import CellConfig

UNSEEN_SEED_BASE = 70_000  # clear of the paper (20,000-49,199), packed (40,000-69,099) and validation seeds
# Objects per case, 16 clutter cases, 88 objects.
PLAN: tuple[int, ...] = (6, 5, 7, 4, 6, 5, 7, 4, 6, 5, 7, 4, 6, 5, 7, 4)


def unseen_case_name(index: int) -> str:
    """File stem of unseen case ``index`` (apart from the paper's case names, so suites never collide)."""
    return f"unseen-{index:02d}-clutter"


def unseen_families(scene: Scene) -> list[str]:
    """Each object's family in the unseen split, in scene order.

    Raises:
        ValueError: naming an object that is no unseen-range family object.
    """
    names = scene_families(scene.model_copy(update={"split": "test"}))
    for index, family in enumerate(names):
        if family is None:
            kind = scene.objects[index].spec.kind
            raise ValueError(f"{scene.name}: object {index} ({kind}) is outside every unseen range")
    return [str(name) for name in names]


def build_unseen_case(env: SimEnv, index: int, objects: int) -> tuple[CaseEntry, Scene]:
    """Case ``index``'s first scene of ``objects`` unseen shapes that passes every check.

    Raises:
        RuntimeError: if no seed passes within ``MAX_ATTEMPTS``.
    """
    name = unseen_case_name(index)
    for attempt in range(MAX_ATTEMPTS):
        seed = UNSEEN_SEED_BASE + 1000 * index + attempt
        scene = make_scene("clutter", objects, seed, "test", env.cell_config.workspace, library="families")
        if len(scene.objects) != objects:
            continue
        families = ",".join(unseen_families(scene))
        metadata = {**scene.metadata, "case": name, "attempts": attempt + 1, "families": families}
        scene = scene.model_copy(update={"name": name, "metadata": metadata})
        check_test_scene(scene, origin=name)
        if heuristic_picks_one(env, scene):
            entry = CaseEntry(
                name=name,
                file=f"{name}.json",
                kind="clutter",
                objects=objects,
                seed=seed,
                attempts=attempt + 1,
            )
            return entry, scene
    raise RuntimeError(f"{name}: no seed in {MAX_ATTEMPTS} attempts gave {objects} graspable unseen shapes")


def build_unseen_suite(out: Path = UNSEEN_CASES_DIR, plan: tuple[int, ...] = PLAN) -> CaseIndex:
    """Build every case of ``plan``, write the scene files and the index into ``out``."""
    out.mkdir(parents=True, exist_ok=True)
    config = CellConfig()
    env = SimEnv(config, HeightmapSpec.from_workspace(config.workspace), split="test", seed=0)
    entries = []
    try:
        for index, objects in enumerate(plan):
            entry, scene = build_unseen_case(env, index, objects)
            scene.save(out / entry.file)
            entries.append(entry)
            print(f"{entry.name}: {objects} objects, seed {entry.seed} ({scene.metadata['families']})")
    finally:
        env.close()
    case_index = CaseIndex(
        generator="python -m adqn.eval.build_unseen",
        total_objects=sum(entry.objects for entry in entries),
        cases=tuple(entries),
    )
    (out / INDEX_FILE).write_text(json.dumps(case_index.model_dump(mode="json"), indent=2) + "\n")
    return case_index


def main(argv: list[str] | None = None) -> int:
    """Command-line entry: build the suite into the package's folder (or ``--out``)."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0] if __doc__ else None)
    parser.add_argument("--out", type=Path, default=UNSEEN_CASES_DIR, help="folder for the scenes and index")
    args = parser.parse_args(argv)
    index = build_unseen_suite(args.out)
    print(f"wrote {len(index.cases)} cases, {index.total_objects} objects, to {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
