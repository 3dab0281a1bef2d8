"""Success per shape family: objects and picks counted per method and family, runs without families left
out."""

from __future__ import annotations

from adqn.eval.families import family_markdown, family_rows
from adqn.eval.metrics import RunRecord
from adqn.eval.runs import RunOutcome, StepLog


def _step(success: bool, picked: int | None) -> StepLog:
    return StepLog("grasp", success, (0, 0), 0, 1.0, 5.0, 0.1, 0, 0, None, True, picked)


def _run(method: str, families: tuple[str | None, ...], steps: list[StepLog]) -> RunOutcome:
    record = RunRecord("unseen-00", len(families))
    return RunOutcome(method, "unseen", 0, record, "cleared", steps=steps, object_families=families)


def test_objects_and_picks_are_counted_per_method_and_family() -> None:
    families = ("cup", "sphere", "cup", None)
    outcomes = [
        _run("adqn", families, [_step(True, 0), _step(False, None), _step(True, 1)]),
        _run("adqn", families, [_step(True, 2)]),
        _run("heuristic", families, [_step(True, 3), _step(True, 0)]),  # object 3 is of no family
        _run("adqn", (), [_step(True, 0)]),  # a paper case: no families, not counted
    ]
    rows = {(r.method, r.family): (r.picked, r.objects) for r in family_rows(outcomes)}
    assert rows == {
        ("adqn", "cup"): (2, 4),
        ("adqn", "sphere"): (1, 2),
        ("heuristic", "cup"): (1, 2),
        ("heuristic", "sphere"): (0, 1),
    }
    table = family_markdown(family_rows(outcomes))
    assert "| family | adqn | heuristic |" in table
    assert "| cup | 2/4 (50.0 %) | 1/2 (50.0 %) |" in table
    assert "| sphere | 1/2 (50.0 %) | 0/1 (0.0 %) |" in table


def test_runs_without_families_give_no_rows() -> None:
    assert family_rows([_run("adqn", (), [_step(True, 0)]), _run("adqn", (None, None), [])]) == []
