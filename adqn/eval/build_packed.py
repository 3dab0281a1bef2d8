"""Build the packed suite and the validation split (``python -m adqn.eval.build_packed [--validation]``).

Packed case ``i`` tries the seeds ``PACKED_SEED_BASE + 1000 i + attempt`` and keeps the first scene
(:func:`adqn.sim.packed.make_packed_scene`) in which every object came to rest in the tray and at most a
third of the objects admit a collision-free top-down grasp at the start (:mod:`adqn.sim.graspable`); that
count goes into the index. The validation split holds paper-style cases (clutter, adhesive rows, stacks;
:func:`adqn.eval.build_cases.build_case`) and packed cases, all of training-split objects and their own
seeds, so checkpoints are chosen without ever touching a test suite.
"""

from __future__ import annotations

import argparse
import json
import logging
from pathlib import Path

import pybullet as p

from adqn.eval.build_cases import build_case, case_name
from adqn.eval.cases import INDEX_FILE, PACKED_CASES_DIR, VALIDATION_CASES_DIR, CaseEntry, CaseIndex
from adqn.perception.grid import HeightmapSpec
from adqn.sim.arrangements import SceneKind
from adqn.sim.env import SimEnv
from adqn.sim.graspable import graspable_objects
from adqn.sim.objects import Split
from adqn.sim.packed import make_packed_scene
from adqn.sim.scene import Scene, load_scene
from adqn.sim.tray import spawn_tray
from hardware.config import CellConfig
from hardware.pybullet.furniture import add_table, connect_direct

logger = logging.getLogger(__name__)

PACKED_CASES = 30
PACKED_SEED_BASE = 40_000
VALIDATION_SEED_BASE = 90_000  # clear of the paper (20,000-49,199) and packed (40,000-69,099) seeds
MAX_ATTEMPTS = 100
VALIDATION_PLAN: tuple[tuple[SceneKind, int], ...] = (
    ("clutter", 6),
    ("adhesive", 5),
    ("stack", 5),
    ("clutter", 4),
    ("adhesive", 6),
    ("stack", 4),
)
VALIDATION_PACKED = 6


def graspable_at_start(scene: Scene) -> int:
    """How many of the scene's objects admit a collision-free top-down grasp as the scene starts."""
    client_id = connect_direct()
    try:
        add_table(client_id, height=scene.table_height)
        obstacles = []
        if scene.tray is not None:
            obstacles.append(
                spawn_tray(client_id, scene.tray, scene.workspace, table_height=scene.table_height)
            )
        bodies = load_scene(client_id, scene)
        fits = graspable_objects(client_id, bodies, obstacles=obstacles, table_height=scene.table_height)
        return len(fits)
    finally:
        p.disconnect(physicsClientId=client_id)


def build_packed_case(
    index: int, *, split: Split = "test", seed_base: int = PACKED_SEED_BASE
) -> tuple[CaseEntry, Scene]:
    """Case ``index``'s first packed scene that keeps every object and is at most a third graspable.

    Raises:
        RuntimeError: if no seed passes within ``MAX_ATTEMPTS``.
    """
    name = case_name(index, "packed")
    for attempt in range(MAX_ATTEMPTS):
        seed = seed_base + 1000 * index + attempt
        scene = make_packed_scene(seed, split)
        planned = int(scene.metadata["wide"]) + int(scene.metadata["tall"])
        if len(scene.objects) != planned:
            continue
        free = graspable_at_start(scene)
        if 3 * free > len(scene.objects):
            continue
        metadata = {**scene.metadata, "case": name, "attempts": attempt + 1, "graspable_at_start": free}
        scene = scene.model_copy(update={"name": name, "metadata": metadata})
        entry = CaseEntry(
            name=name,
            file=f"{name}.json",
            kind="packed",
            objects=len(scene.objects),
            seed=seed,
            attempts=attempt + 1,
            graspable_at_start=free,
        )
        return entry, scene
    raise RuntimeError(f"{name}: no seed in {MAX_ATTEMPTS} attempts gave a packed scene a third graspable")


def _write(out: Path, built: list[tuple[CaseEntry, Scene]], *, generator: str, split: Split) -> CaseIndex:
    out.mkdir(parents=True, exist_ok=True)
    for entry, scene in built:
        scene.save(out / entry.file)
        logger.info(
            "%s: %d objects, seed %d, %s graspable at start",
            entry.name,
            entry.objects,
            entry.seed,
            entry.graspable_at_start,
        )
    index = CaseIndex(
        generator=generator,
        split=split,
        total_objects=sum(entry.objects for entry, _ in built),
        cases=tuple(entry for entry, _ in built),
    )
    (out / INDEX_FILE).write_text(json.dumps(index.model_dump(mode="json"), indent=2) + "\n")
    return index


def build_packed_suite(out: Path = PACKED_CASES_DIR, cases: int = PACKED_CASES) -> CaseIndex:
    """Build the packed suite's scene files and index into ``out``."""
    built = [build_packed_case(i) for i in range(cases)]
    return _write(out, built, generator="python -m adqn.eval.build_packed", split="test")


def build_validation(out: Path = VALIDATION_CASES_DIR) -> CaseIndex:
    """Build the validation split (training objects, own seeds) into ``out``."""
    config = CellConfig()
    env = SimEnv(config, HeightmapSpec.from_workspace(config.workspace), split="train", seed=0)
    built: list[tuple[CaseEntry, Scene]] = []
    try:
        for index, (kind, objects) in enumerate(VALIDATION_PLAN):
            case = build_case(env, index, kind, objects, split="train", seed_base=VALIDATION_SEED_BASE)
            scene = case.scene.model_copy(update={"name": f"val-{case.entry.name}"})
            entry = case.entry.model_copy(
                update={
                    "name": scene.name,
                    "file": f"{scene.name}.json",
                    "graspable_at_start": graspable_at_start(scene),
                }
            )
            built.append((entry, scene))
    finally:
        env.close()
    for i in range(VALIDATION_PACKED):
        entry, scene = build_packed_case(
            len(VALIDATION_PLAN) + i, split="train", seed_base=VALIDATION_SEED_BASE
        )
        scene = scene.model_copy(update={"name": f"val-{entry.name}"})
        built.append((entry.model_copy(update={"name": scene.name, "file": f"{scene.name}.json"}), scene))
    return _write(out, built, generator="python -m adqn.eval.build_packed --validation", split="train")


def main(argv: list[str] | None = None) -> int:
    """Command-line entry: build the packed suite (or, with ``--validation``, the validation split)."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0] if __doc__ else None)
    parser.add_argument("--validation", action="store_true", help="build the validation split instead")
    parser.add_argument("--out", type=Path, default=None, help="folder for the scene files and index")
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    if args.validation:
        index = build_validation(args.out or VALIDATION_CASES_DIR)
    else:
        index = build_packed_suite(args.out or PACKED_CASES_DIR)
    print(f"wrote {len(index.cases)} cases, {index.total_objects} objects")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
