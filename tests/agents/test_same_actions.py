"""The agents' refactor kept every decision: a short heuristic and random evaluation pinned step by step.

The expected values were recorded with `adqn eval --quick --method heuristic --method random` before the
agents became one package (one ``act(observation)``, made by the registry); the same seeds must give the
same actions, outcomes and end reasons.
"""

from __future__ import annotations

import pytest

from adqn.agents import AgentSpec
from adqn.eval.cases import load_cases
from adqn.eval.protocol import ProtocolConfig, evaluate

# (primitive, pixel, rotation, success) of every executed action.
HEURISTIC_CASE_01 = [
    ("grasp", [89, 139], 2, True),
    ("grasp", [141, 167], 3, True),
    ("grasp", [147, 140], 0, True),
    ("grasp", [135, 191], 4, True),
]
RANDOM_CASE_02 = [
    ("grasp", [139, 173], 9, True),
    ("grasp", [137, 110], 7, False),
    ("grasp", [165, 94], 15, True),
]


@pytest.mark.parametrize(
    ("method", "case", "seed", "steps", "end"),
    [
        ("heuristic", "case-01-adhesive", 1000, HEURISTIC_CASE_01, "cleared"),
        ("random", "case-02-stack", 2000, RANDOM_CASE_02, "workspace-empty"),
    ],
)
def test_same_seed_same_actions(
    method: str, case: str, seed: int, steps: list[tuple[str, list[int], int, bool]], end: str
) -> None:
    # One case is index 0 of its suite, so the base seed is the run's seed (as case 1 or 2 of --quick).
    config = ProtocolConfig(runs=1, seed=seed, strip_cases=0)
    [outcome] = evaluate(
        [AgentSpec.parse(method)], load_cases(names=[case]), config, workers=1, progress=False
    )
    run = outcome.to_dict()
    assert run["seed"] == seed
    got = [(s["primitive"], s["pixel"], s["rotation"], s["success"]) for s in run["steps"]]
    assert got == steps
    assert run["end"] == end
    assert run["picks"] == sum(success for *_, success in steps)
