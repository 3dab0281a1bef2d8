"""``adqn eval --record``: every run as a Rerun recording, one cycle per action, with the model's Q maps."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from adqn.cli.main import main
from tests.eval.test_perturbed_eval import _one_case
from tests.recording.test_rrd import batches, rows_with
from tests.rl.conftest import tiny_overrides


@pytest.mark.slow
def test_every_run_is_recorded_with_each_action_and_a_model_s_q_maps(tmp_path: Path) -> None:
    out, record, model = tmp_path / "ev", tmp_path / "rec", tmp_path / "untrained"
    # An untrained tiny network over the cases' workspace (64 x 64 cells of 7 mm): a real model's path.
    train = ["train", "--out", str(model), "--max-actions", "0", "--no-progress"]
    assert (
        main([*train, *(a for k, v in tiny_overrides().items() for a in ("--set", f"{k}={json.dumps(v)}"))])
        == 0
    )
    argv = ["eval", "--cases", str(_one_case(tmp_path, "case-10-adhesive")), "--method", "heuristic"]
    argv += ["--model", f"tiny={model}", "--runs", "1", "--workers", "1", "--timing-repeats", "0"]
    argv += ["--strip-cases", "0", "--no-progress", "--out", str(out), "--record", str(record)]
    assert main(argv) == 0
    runs = {run["method"]: run for run in map(json.loads, (out / "runs.jsonl").read_text().splitlines())}
    assert sorted(path.name for path in record.iterdir()) == [
        "paper-heuristic-case-10-adhesive-run0.rrd",
        "paper-tiny-case-10-adhesive-run0.rrd",
    ]
    for method, run in runs.items():
        found = batches(record / f"paper-{method}-case-10-adhesive-run0.rrd")
        steps = list(range(1, len(run["steps"]) + 1))
        outcomes = [text for _, (text,) in rows_with(found["/timeline/outcome"], "TextLog:text")]
        assert len(outcomes) == len(steps), method
        for text, step in zip(outcomes, run["steps"], strict=True):
            expected = (
                "shifted" if step["primitive"] == "shift" else "picked" if step["success"] else "missed"
            )
            assert text.split(": ")[1].split(",")[0] == expected
        poses = rows_with(found["/base/action"], "Transform3D:translation")
        assert [cycle for cycle, _ in poses] == steps
        frames = rows_with(found["/base/cameras/overhead/color"], "EncodedImage:blob")
        assert [cycle for cycle, _ in frames] == steps
    # The network's Q maps of the chosen rotation are there for the model, not for the scripted agent.
    q_rows = rows_with(
        batches(record / "paper-tiny-case-10-adhesive-run0.rrd")["/heightmap/grasp_q"], "Image:buffer"
    )
    assert [cycle for cycle, _ in q_rows] == list(range(1, len(runs["tiny"]["steps"]) + 1))
    assert "/heightmap/grasp_q" not in batches(record / "paper-heuristic-case-10-adhesive-run0.rrd")
