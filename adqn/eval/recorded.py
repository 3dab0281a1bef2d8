"""Table 2 from runs already made: the runs of earlier evaluations gathered into one benchmark.

A Table 2 with every method on a suite can take days of runs on a small machine, made by several
`adqn eval` calls at different times and loads. `adqn eval --from-runs DIR...` gathers them instead of
running again: every (method, case, run) the protocol asks for must be in exactly one of the folders, with
the protocol's seed, the same model file (by sha256) and the same cell (perturbation, table leveling). The
decision times are then timed once in this process, apart from the runs, so the figures that depend on
them (mean time, picks per hour) come from one quiet measurement, not from the loads the runs ran under.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path

from adqn.agents import AgentSpec
from adqn.eval.cases import EvalCase
from adqn.eval.protocol import ProtocolConfig, make_tasks
from adqn.eval.runs import RunOutcome, read_run_outcomes
from adqn.inference.model_card import sha256_of
from adqn.sim.perturb import Perturbation
from hardware.config import CellConfig

RESULTS_FILE = "results.json"
RUNS_FILE = "runs.jsonl"
_SHOWN = 5  # missing runs named in the error before "and N more"


class RecordedRunsError(ValueError):
    """The folders do not hold the benchmark asked for; the message says what is missing or differs."""


def recorded_outcomes(
    folders: Sequence[Path],
    methods: Sequence[AgentSpec],
    cases: Sequence[EvalCase],
    config: ProtocolConfig,
    *,
    cell: CellConfig,
) -> list[RunOutcome]:
    """The runs of ``methods`` on ``cases`` under ``config``, read from evaluation folders.

    Args:
        folders: ``--out`` folders of earlier `adqn eval` calls (results.json and runs.jsonl in each).
        methods: the prepared methods, as for :func:`adqn.eval.protocol.evaluate`.
        cases: the cases of the selected suites.
        config: runs per case, base seed, perturbation and leveling the runs must have been made with.
        cell: the simulated cell.

    Returns:
        The outcomes in the order :func:`adqn.eval.protocol.evaluate` returns them (no pictures).

    Raises:
        RecordedRunsError: a folder that is not an evaluation, one made in another cell or with another
            model file, a run found twice, a seed that is not the protocol's, or runs missing.
    """
    found: dict[tuple[str, str, str, int], tuple[RunOutcome, Path]] = {}
    for folder in folders:
        for outcome in _read_folder(folder, methods, config):
            key = (outcome.method, outcome.suite, outcome.record.case, outcome.record.run)
            if key in found:
                raise RecordedRunsError(
                    f"run {key[3]} of {key[0]} on {key[1]} case {key[2]} is in both {found[key][1]} and "
                    f"{folder}; give each run once"
                )
            found[key] = (outcome, folder)
    outcomes, missing = [], []
    for task in make_tasks(methods, cases, config, cell):
        key = (task.method.name, task.case.suite, task.case.name, task.run)
        if key not in found:
            missing.append(f"{key[0]} on {key[1]} case {key[2]} run {key[3]}")
            continue
        outcome, folder = found[key]
        if outcome.record.seed != task.seed:
            raise RecordedRunsError(
                f"{folder}: run {task.run} of {task.method.name} on {task.case.name} has seed "
                f"{outcome.record.seed}, the protocol's is {task.seed} (--seed {config.seed}); give the "
                "--seed those runs were made with"
            )
        outcomes.append(replace(outcome, case_index=task.case_index))
    if missing:
        more = f" and {len(missing) - _SHOWN} more" if len(missing) > _SHOWN else ""
        raise RecordedRunsError(
            f"no recorded run of {', '.join(missing[:_SHOWN])}{more} in {', '.join(map(str, folders))} "
            f"(--runs {config.runs} asks for runs 0-{config.runs - 1} of every case); run them with "
            "`adqn eval` (same --seed) and add that --out folder, or leave those methods, suites or runs out"
        )
    return outcomes


def _read_folder(folder: Path, methods: Sequence[AgentSpec], config: ProtocolConfig) -> list[RunOutcome]:
    """The runs of ``folder`` that belong to ``methods``, after checking the folder's cell and models."""
    results, runs = folder / RESULTS_FILE, folder / RUNS_FILE
    if not results.is_file() or not runs.is_file():
        raise RecordedRunsError(
            f"{folder}: no {RESULTS_FILE} and {RUNS_FILE}; give folders an `adqn eval --out` wrote"
        )
    info = json.loads(results.read_text())
    _check_cell(folder, info.get("config", {}), config)
    recorded = {m["name"]: m for m in info.get("methods", [])}
    wanted = {m.name: m for m in methods}
    for name in recorded.keys() & wanted.keys():
        _check_model(folder, recorded[name], wanted[name])
    return [o for o in read_run_outcomes(runs) if o.method in wanted]


def _check_cell(folder: Path, recorded: dict[str, object], config: ProtocolConfig) -> None:
    """The recorded runs' cell must be the one asked for: the same perturbation and leveling."""
    perturbation = (config.perturbation or Perturbation()).changes()
    if (recorded.get("perturbation") or {}) != perturbation:
        raise RecordedRunsError(
            f"{folder}: its runs were made with --perturb {recorded.get('perturbation') or 'none'}, not "
            f"{perturbation or 'none'}; give the same --perturb"
        )
    if bool(recorded.get("level_table", False)) != config.level_table:
        flag = "with" if recorded.get("level_table") else "without"
        raise RecordedRunsError(f"{folder}: its runs were made {flag} --level-table; give the same")


def _check_model(folder: Path, recorded: dict[str, str], method: AgentSpec) -> None:
    """A method's recorded runs must be of the model file given now (by sha256), or scripted as now."""
    if recorded.get("kind") != method.kind:
        raise RecordedRunsError(
            f"{folder}: {method.name} was a {recorded.get('kind')} method there, a {method.kind} one here"
        )
    if method.model_path is None or "sha256" not in recorded:
        return
    if sha256_of(method.model_path) != recorded["sha256"]:
        raise RecordedRunsError(
            f"{folder}: its {method.name} runs are of another model file than {method.model_path} "
            f"(sha256 {recorded['sha256'][:12]}...); name the model those runs used"
        )
