"""`adqn eval --from-runs`: Table 2 gathered from earlier evaluations' runs, with the decision times timed
once apart from them, and every way the folders can fail to hold the benchmark asked for refused by name."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from adqn.agents import AgentSpec
from adqn.cli.main import main
from adqn.eval.cases import CASES_DIR, load_cases
from adqn.eval.metrics import ActionRecord, RunRecord
from adqn.eval.protocol import ProtocolConfig, run_seed
from adqn.eval.recorded import RecordedRunsError, recorded_outcomes
from adqn.eval.runs import RunOutcome, StepLog
from adqn.sim.perturb import parse_perturbations
from hardware.config import CellConfig
from tests.eval.test_suites import _one_case_folder

CASES = ("case-00-clutter", "case-01-adhesive")


def _step(success: bool) -> StepLog:
    return StepLog("grasp", success, (10, 20), 3, 1.5, 5.0, 2.0, 1, 0, None, True, 0 if success else None)


def _outcome(method: str, case: str, run: int, seed: int) -> RunOutcome:
    steps = [_step(False), _step(True)]
    actions = [ActionRecord(s.primitive, s.success, s.sim_time, s.inference_time, True) for s in steps]
    record = RunRecord(case, 1, actions, seed=seed, run=run)
    return RunOutcome(method, "paper", -1, record, "cleared", steps)


def _folder(path: Path, runs: list[RunOutcome], *, methods: list[dict[str, str]], **config: object) -> Path:
    """An evaluation folder as `adqn eval --out` writes it, holding ``runs``."""
    path.mkdir()
    recorded = {"perturbation": {}, "level_table": False, **config}
    (path / "results.json").write_text(json.dumps({"config": recorded, "methods": methods}))
    (path / "runs.jsonl").write_text("".join(json.dumps(o.to_dict()) + "\n" for o in runs))
    return path


def _random_runs(runs: int = 2) -> list[RunOutcome]:
    return [_outcome("random", c, k, run_seed(0, i, k)) for i, c in enumerate(CASES) for k in range(runs)]


def _gather(folders: list[Path], methods: list[AgentSpec], config: ProtocolConfig) -> list[RunOutcome]:
    return recorded_outcomes(folders, methods, load_cases(CASES_DIR, names=CASES), config, cell=CellConfig())


RANDOM = {"name": "random", "kind": "random", "model": ""}
HEURISTIC = {"name": "heuristic", "kind": "heuristic", "model": ""}


def test_runs_from_two_folders_come_back_in_the_protocols_order_with_their_case_index(tmp_path: Path) -> None:
    heuristic = [_outcome("heuristic", c, k, run_seed(0, i, k)) for i, c in enumerate(CASES) for k in (1, 0)]
    a = _folder(tmp_path / "a", _random_runs(), methods=[RANDOM])
    b = _folder(tmp_path / "b", heuristic[::-1], methods=[HEURISTIC])
    methods = [AgentSpec.parse("heuristic"), AgentSpec.parse("random")]
    got = _gather([a, b], methods, ProtocolConfig(runs=2))
    keys = [(o.method, o.record.case, o.record.run, o.case_index) for o in got]
    assert keys == [
        (m, c, k, i) for m in ("heuristic", "random") for i, c in enumerate(CASES) for k in range(2)
    ]
    first = next(o for o in heuristic if o.record.case == CASES[0] and o.record.run == 0)
    assert got[0].to_dict() == first.to_dict()


def test_missing_runs_are_named_with_what_to_do(tmp_path: Path) -> None:
    a = _folder(tmp_path / "a", _random_runs(runs=1), methods=[RANDOM])
    with pytest.raises(RecordedRunsError, match=r"random on paper case case-00-clutter run 1.*run them with"):
        _gather([a], [AgentSpec.parse("random")], ProtocolConfig(runs=2))
    with pytest.raises(RecordedRunsError, match="heuristic on paper case case-00-clutter run 0"):
        _gather([a], [AgentSpec.parse("heuristic")], ProtocolConfig(runs=1))


def test_a_run_in_two_folders_another_seed_or_another_cell_is_refused(tmp_path: Path) -> None:
    runs = _random_runs()
    a = _folder(tmp_path / "a", runs, methods=[RANDOM])
    b = _folder(tmp_path / "b", runs[:1], methods=[RANDOM])
    random = [AgentSpec.parse("random")]
    with pytest.raises(RecordedRunsError, match="in both"):
        _gather([a, b], random, ProtocolConfig(runs=2))
    with pytest.raises(RecordedRunsError, match=r"has seed 0, the protocol's is 5 \(--seed 5\)"):
        _gather([a], random, ProtocolConfig(runs=2, seed=5))
    noisy = ProtocolConfig(runs=2, perturbation=parse_perturbations(["depth_noise=2"]))
    with pytest.raises(RecordedRunsError, match="--perturb none, not"):
        _gather([a], random, noisy)
    with pytest.raises(RecordedRunsError, match="without --level-table"):
        _gather([a], random, ProtocolConfig(runs=2, level_table=True))
    with pytest.raises(RecordedRunsError, match=r"no results\.json"):
        _gather([tmp_path], random, ProtocolConfig(runs=2))


def test_runs_of_another_model_file_are_refused(tmp_path: Path) -> None:
    model = tmp_path / "m.onnx"
    model.write_bytes(b"today's model")
    runs = [_outcome("m", c, 0, run_seed(0, i, 0)) for i, c in enumerate(CASES)]
    a = _folder(tmp_path / "a", runs, methods=[{"name": "m", "kind": "model", "sha256": "0" * 64}])
    spec = AgentSpec(name="m", kind="model", model_path=model)
    with pytest.raises(RecordedRunsError, match=r"another model file than .*m\.onnx"):
        _gather([a], [spec], ProtocolConfig(runs=1))


@pytest.mark.slow
def test_two_evaluations_gathered_give_their_figures_with_the_inference_timed_here(tmp_path: Path) -> None:
    cases = _one_case_folder(tmp_path / "cases")
    base = ["eval", "--cases", str(cases), "--runs", "1", "--workers", "1", "--no-progress"]
    for method in ("random", "heuristic"):
        argv = [*base, "--method", method, "--timing-repeats", "0", "--out", str(tmp_path / method)]
        assert main(argv) == 0
    out = tmp_path / "both"
    froms = ["--from-runs", str(tmp_path / "random"), "--from-runs", str(tmp_path / "heuristic")]
    argv = [*base, "--method", "random", "--method", "heuristic", *froms, "--timing-repeats", "2"]
    assert main([*argv, "--out", str(out)]) == 0
    gathered = {r["method"]: r for r in json.loads((out / "results.json").read_text())["results"]}
    for method in ("random", "heuristic"):
        alone = json.loads((tmp_path / method / "results.json").read_text())["results"][0]
        row = gathered[method]
        for key in ("success_rate", "actions", "grasp_efficiency", "objects_lost", "mean_motion_time"):
            assert row[key] == alone[key]
        assert row["inference_timed_apart"] and not alone["inference_timed_apart"]
        assert row["mean_inference_time_in_runs"] == pytest.approx(alone["mean_inference_time"])
        lines = (tmp_path / method / "runs.jsonl").read_text().splitlines()
        assert all(line in (out / "runs.jsonl").read_text() for line in lines)
    assert "median of 2 timed decisions" in (out / "report.md").read_text()


def test_the_cli_refuses_missing_runs_and_writes_nothing(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    a = _folder(tmp_path / "a", _random_runs(runs=1), methods=[RANDOM])
    out = tmp_path / "out"
    argv = ["eval", "--method", "heuristic", "--from-runs", str(a), "--timing-repeats", "0", "--quick"]
    assert main([*argv, "--out", str(out)]) == 2
    error = capsys.readouterr().err
    assert "--from-runs: no recorded run of heuristic on paper case case-00-clutter run 0" in error
    assert not out.exists()
