"""Training episodes recorded for Rerun: every N-th episode, with what the learner saw, its Q maps and what
it did, read back by rerun-sdk."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from adqn.cli.main import main
from tests.recording.test_rrd import batches, rows_with
from tests.rl.conftest import tiny_overrides


def _flags(**extra: object) -> list[str]:
    overrides = tiny_overrides(episode={"objects": 3, "max_actions": 2}, **extra)
    return [arg for key, value in overrides.items() for arg in ("--set", f"{key}={json.dumps(value)}")]


@pytest.mark.slow
def test_every_second_episode_is_recorded_with_its_views_q_maps_and_actions(tmp_path: Path) -> None:
    run = tmp_path / "run"
    argv = ["train", "--out", str(run), "--max-actions", "8", "--no-progress", "--record-every", "2"]
    assert main([*argv, *_flags()]) == 0
    log = [json.loads(line) for line in (run / "log.jsonl").read_text().splitlines()]
    by_episode: dict[int, list[dict[str, object]]] = {}
    for record in log:
        by_episode.setdefault(int(record["episode"]), []).append(record)  # type: ignore[call-overload]
    recorded = sorted(path.name for path in (run / "recordings").iterdir())
    assert recorded == [f"episode-{episode:05d}.rrd" for episode in sorted(by_episode) if episode % 2 == 0]
    assert recorded, "8 actions of 2-action episodes include an even-numbered episode"
    episode = int(recorded[0][len("episode-") : -len(".rrd")])
    found = batches(run / "recordings" / recorded[0])
    actions = [int(record["action"]) for record in by_episode[episode]]  # type: ignore[call-overload]
    for entity in ("/base/cameras/overhead/color", "/base/cameras/oblique/depth", "/heightmap/grasp_q"):
        column = next(n for n in found[entity][0].schema.names if n.endswith((":blob", ":buffer")))
        assert [cycle for cycle, _ in rows_with(found[entity], column)] == actions, entity
    poses = rows_with(found["/base/action"], "Transform3D:translation")
    assert [cycle for cycle, _ in poses] == actions
    outcomes = [text for _, (text,) in rows_with(found["/timeline/outcome"], "TextLog:text")]
    assert len(outcomes) == len(actions)
    for text, record in zip(outcomes, by_episode[episode], strict=True):
        assert f"reward {float(record['reward']):+.2f}" in text  # type: ignore[arg-type]
    assert np.isfinite([translation[0] for _, translation in poses]).all()


def test_record_every_is_checked_before_training(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    base = ["train", "--out", str(tmp_path / "run"), "--max-actions", "1", "--no-progress"]
    assert main([*base, "--record-every", "-1"]) == 2
    assert "--record-every must be 0" in capsys.readouterr().err
    assert main([*base, "--record-every", "2", "--actors", "2"]) == 2
    assert "leave out --actors" in capsys.readouterr().err
    assert not (tmp_path / "run").exists()
