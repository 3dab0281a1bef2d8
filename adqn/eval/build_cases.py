"""Build the 30 committed test cases of the benchmark (run once: ``python -m adqn.eval.build_cases``).

The plan below fixes each case's kind and object count (10 clutter, 10 adhesive rows, 10 stacks;
3 to 7 objects each, 147 in all, as in the paper's test set). Case ``i`` tries the seeds
``SEED_BASE + 1000 i + attempt`` for attempt 0, 1, 2, ... and keeps the first scene that

- holds exactly the planned number of objects (a generator may lose objects that bounce out),
- holds only test objects (random URDFs 900-999 and procedural blocks; never VPG's training meshes),
- and in which the heuristic agent picks at least one object within m grasps (graspable in principle).

The seed and the number of attempts are written into the index, so every case can be rebuilt alone.
"""

from __future__ import annotations

import argparse
import json
import logging
from dataclasses import dataclass
from pathlib import Path

from adqn.agents import HeuristicAgent, Observation
from adqn.eval.cases import CASES_DIR, INDEX_FILE, CaseEntry, CaseIndex, check_test_scene
from adqn.perception.grid import HeightmapSpec
from adqn.perception.heightmap import make_heightmaps
from adqn.sim.arrangements import SceneKind, make_scene
from adqn.sim.env import SimEnv
from adqn.sim.objects import Split
from adqn.sim.scene import Scene
from hardware.config import CellConfig

logger = logging.getLogger(__name__)

SEED_BASE = 20_000
MAX_ATTEMPTS = 200
# Interleaved so that any prefix of the list mixes the three kinds.
COUNTS: tuple[tuple[int, int, int], ...] = tuple(
    zip(
        (7, 6, 5, 4, 3, 7, 6, 5, 4, 5),  # 52 objects
        (4, 5, 6, 3, 4, 5, 6, 4, 5, 6),  # 48
        (4, 5, 6, 3, 4, 5, 6, 4, 5, 5),  # 47
        strict=True,
    )
)
KINDS: tuple[SceneKind, SceneKind, SceneKind] = ("clutter", "adhesive", "stack")
PLAN: tuple[tuple[SceneKind, int], ...] = tuple(
    (kind, count) for counts in COUNTS for kind, count in zip(KINDS, counts, strict=True)
)


@dataclass(frozen=True)
class BuiltCase:
    """A scene that passed the checks, with the seed that made it."""

    entry: CaseEntry
    scene: Scene


def case_seed(index: int, attempt: int) -> int:
    """Seed of attempt ``attempt`` for case ``index``."""
    return SEED_BASE + 1000 * index + attempt


def case_name(index: int, kind: str) -> str:
    """File stem of case ``index``."""
    return f"case-{index:02d}-{kind}"


def heuristic_picks_one(env: SimEnv, scene: Scene) -> bool:
    """Whether the heuristic agent picks an object within m grasps (the case is graspable in principle)."""
    env.reset(scene=scene)
    agent = HeuristicAgent()
    for _ in range(len(scene.objects)):
        frames = env.capture()
        decision = agent.act(Observation(frames, make_heightmaps(frames, env.spec)), top_k=1)
        if not decision.actions:
            return False
        if env.step(decision.actions[0]).success:
            return True
    return False


def build_case(
    env: SimEnv,
    index: int,
    kind: SceneKind,
    objects: int,
    *,
    split: Split = "test",
    seed_base: int = SEED_BASE,
) -> BuiltCase:
    """The first scene of the case's seed sequence that passes every check.

    ``split`` "train" with another ``seed_base`` builds a validation case of training objects.

    Raises:
        RuntimeError: if no seed passes within ``MAX_ATTEMPTS``.
    """
    name = case_name(index, kind)
    workspace = env.cell_config.workspace
    for attempt in range(MAX_ATTEMPTS):
        seed = case_seed(index, attempt) - SEED_BASE + seed_base
        # "urdf" keeps dropped objects to the split's URDFs; rows and stacks are procedural blocks.
        scene = make_scene(kind, objects, seed, split, workspace, library="urdf")
        if len(scene.objects) != objects:
            continue
        metadata = {**scene.metadata, "case": name, "attempts": attempt + 1}
        scene = scene.model_copy(update={"name": name, "metadata": metadata})
        if split == "test":
            check_test_scene(scene, origin=name)
        if not heuristic_picks_one(env, scene):
            continue
        entry = CaseEntry(
            name=name, file=f"{name}.json", kind=kind, objects=objects, seed=seed, attempts=attempt + 1
        )
        return BuiltCase(entry, scene)
    raise RuntimeError(f"{name}: no seed in {MAX_ATTEMPTS} attempts gave {objects} graspable test objects")


def build_all(out: Path = CASES_DIR, *, verbose: bool = True) -> CaseIndex:
    """Build every case of :data:`PLAN`, write the scene files and the index into ``out``."""
    config = CellConfig()
    # Carrying to the bin is not needed to tell whether a pick works.
    env = SimEnv(config, HeightmapSpec.from_workspace(config.workspace), split="test", seed=0)
    built = []
    try:
        for index, (kind, objects) in enumerate(PLAN):
            case = build_case(env, index, kind, objects)
            case.scene.save(out / case.entry.file)
            built.append(case.entry)
            if verbose:
                entry = case.entry
                logger.info(
                    "%s: %d objects, seed %d (attempt %d)", entry.name, objects, entry.seed, entry.attempts
                )
    finally:
        env.close()
    case_index = CaseIndex(
        generator="python -m adqn.eval.build_cases",
        total_objects=sum(entry.objects for entry in built),
        cases=tuple(built),
    )
    (out / INDEX_FILE).write_text(json.dumps(case_index.model_dump(mode="json"), indent=2) + "\n")
    return case_index


def main(argv: list[str] | None = None) -> int:
    """Command-line entry: build the cases into the package's case folder (or ``--out``)."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0] if __doc__ else None)
    parser.add_argument("--out", type=Path, default=CASES_DIR, help="folder for the scene files and index")
    args = parser.parse_args(argv)
    # A module run on its own, outside the adqn CLI (which configures logging for its subcommands).
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    args.out.mkdir(parents=True, exist_ok=True)
    index = build_all(args.out)
    print(f"wrote {len(index.cases)} cases, {index.total_objects} objects, to {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
