"""Success per shape family: which of the procedural families (:mod:`adqn.sim.families`) a method picks.

A case's objects are matched to a family by their dimensions (``family_of`` on the scene's split), and
each grasp's picked object is named by its place in the scene, so the table counts, per method and
family, the objects the runs had to pick and those they picked.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

from adqn.eval.runs import RunOutcome
from adqn.sim.families import family_of
from adqn.sim.scene import Scene


@dataclass(frozen=True)
class FamilyRow:
    """One method's objects of one family, over all its runs of one suite."""

    suite: str
    method: str
    family: str
    objects: int
    picked: int

    @property
    def success(self) -> float:
        """Share of the family's objects picked."""
        return self.picked / self.objects if self.objects else 0.0


def scene_families(scene: Scene) -> tuple[str | None, ...]:
    """Each object's family in the scene's split, in scene order (None: of no family)."""
    return tuple(family_of(obj.spec, scene.split) for obj in scene.objects)


def family_rows(outcomes: Sequence[RunOutcome]) -> list[FamilyRow]:
    """Objects and picks per (suite, method, family), over the runs whose objects have families and whose
    picked objects are known; in first-seen order of method and alphabetical order of family."""
    objects: dict[tuple[str, str, str], int] = {}
    picked: dict[tuple[str, str, str], int] = {}
    for outcome in outcomes:
        families = outcome.object_families
        if not any(families):
            continue
        for family in families:
            if family is not None:
                key = (outcome.suite, outcome.method, family)
                objects[key] = objects.get(key, 0) + 1
        for step in outcome.steps:
            index = step.picked_object
            if index is not None and index < len(families) and families[index] is not None:
                key = (outcome.suite, outcome.method, str(families[index]))
                picked[key] = picked.get(key, 0) + 1
    methods = list(dict.fromkeys((suite, method) for suite, method, _ in objects))
    keys = [(s, m, f) for s, m in methods for f in sorted(f for s2, m2, f in objects if (s2, m2) == (s, m))]
    return [FamilyRow(*key, objects=objects[key], picked=picked.get(key, 0)) for key in keys]


def family_markdown(rows: Sequence[FamilyRow]) -> str:
    """A table of families by method: picked of objects and the share, per suite."""
    lines: list[str] = []
    for suite in dict.fromkeys(r.suite for r in rows):
        mine = [r for r in rows if r.suite == suite]
        methods = list(dict.fromkeys(r.method for r in mine))
        cells = {(r.method, r.family): r for r in mine}
        lines += [f"{suite} suite, objects picked of the family's objects over all runs:", ""]
        lines += ["| family | " + " | ".join(methods) + " |", "|---" * (len(methods) + 1) + "|"]
        for family in sorted({r.family for r in mine}):
            row = [cells.get((m, family)) for m in methods]
            text = [f"{r.picked}/{r.objects} ({100 * r.success:.1f} %)" if r else "-" for r in row]
            lines.append(f"| {family} | " + " | ".join(text) + " |")
        lines.append("")
    return "\n".join(lines)
