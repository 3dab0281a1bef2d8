"""A 30-action training run in the simulated cell completes, checkpoints, is killed, resumes, and its log
is continuous."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import torch

from adqn.cli.main import main
from adqn.cpu import auto_precision, read_cpu_info
from adqn.inference.predictor import load_checkpoint as load_model
from adqn.model.checkpoint import load_checkpoint, save_checkpoint
from adqn.perception.heightmap import Heightmaps
from adqn.policy import state_value
from adqn.rl.config import Q_LEARNING, TrainConfig, make_train_config
from adqn.rl.learner import QLearner
from adqn.rl.provenance import source_commit
from adqn.rl.replay import ReplayBuffer
from tests.rl.conftest import q_tolerance, tiny_overrides

pytestmark = pytest.mark.slow


def _set_flags(overrides: dict[str, object]) -> list[str]:
    flags = []
    for key, value in overrides.items():
        flags += ["--set", f"{key}={json.dumps(value)}"]
    return flags


def _actions(log: Path) -> list[int]:
    return [json.loads(line)["action"] for line in log.read_text().splitlines() if line.strip()]


def test_training_survives_a_kill_and_resumes(tmp_path: Path) -> None:
    run = tmp_path / "run"
    flags = [
        "train",
        "--out",
        str(run),
        "--max-actions",
        "30",
        "--no-progress",
        *_set_flags(tiny_overrides()),
    ]
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    proc = subprocess.Popen([sys.executable, "-m", "adqn.cli.main", *flags], env=env)
    log = run / "log.jsonl"
    checkpoint = run / "checkpoints" / "latest.pt"
    try:
        deadline = time.monotonic() + 240
        # Kill it once a checkpoint exists and a few actions past it are logged.
        while time.monotonic() < deadline and proc.poll() is None:
            if checkpoint.exists() and log.exists() and len(_actions(log)) >= 13:
                break
            time.sleep(0.2)
        assert proc.poll() is None, "the run ended before it could be killed"
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
    saved = load_checkpoint(checkpoint)["actions"]
    assert saved >= 10 and saved % 10 == 0
    assert len(_actions(log)) > saved  # actions after the checkpoint were logged, then lost with the kill

    resume = ["train", "--out", str(run), "--max-actions", "30", "--no-progress", "--resume"]
    assert main([*resume, *_set_flags(tiny_overrides())]) == 0

    assert _actions(log) == list(range(1, 31))
    assert all(isinstance(json.loads(line)["explored"], bool) for line in log.read_text().splitlines())
    final = load_checkpoint(checkpoint)
    assert final["actions"] == 30
    assert final["learner"]["updates"] > 0
    assert (run / "curve.png").stat().st_size > 0
    # What the model card will say: how to reproduce the run, and which code trained it.
    assert final["train_command"].endswith("--out runs/run --max-actions 30")
    assert final["commit"] == source_commit()


def test_a_run_saved_with_the_old_bf16_default_resumes(tmp_path: Path) -> None:
    run = tmp_path / "run"
    assert (
        main(
            ["train", "--out", str(run), "--max-actions", "2", "--no-progress", *_set_flags(tiny_overrides())]
        )
        == 0
    )
    # What the cpu preset stored before "auto": bf16 with channels_last, and no record of how it computed.
    config_path, checkpoint_path = run / "config.json", run / "checkpoints" / "latest.pt"
    config_path.write_text(
        json.dumps({**json.loads(config_path.read_text()), "precision": "bf16", "channels_last": True})
    )
    old = load_checkpoint(checkpoint_path)
    del old["compute"], old["computes"]
    save_checkpoint(checkpoint_path, old)
    resume = ["train", "--out", str(run), "--no-progress", "--resume"]
    assert main([*resume, "--max-actions", "4"]) == 0  # as saved: bf16, warned where it is not native
    first = load_checkpoint(checkpoint_path)
    assert first["actions"] == 4
    assert (first["compute"]["precision"], first["compute"]["channels_last"]) == ("bf16", True)
    # How it computes may change on resume (it changes rounding, not what is learned); it is recorded.
    assert (
        main([*resume, "--max-actions", "6", "--set", "precision=auto", "--set", "channels_last=auto"]) == 0
    )
    second = load_checkpoint(checkpoint_path)
    choice = auto_precision(read_cpu_info())
    assert second["compute"]["precision"] == choice.precision and second["compute"]["reason"] == choice.reason
    assert second["computes"] == [first["compute"], second["compute"]]
    assert json.loads(config_path.read_text())["precision"] == "auto"
    # What it learns may not change.
    assert main([*resume, "--max-actions", "8", "--set", "gamma=0.7"]) == 2


def test_a_second_run_into_the_same_folder_is_refused(tmp_path: Path) -> None:
    run = tmp_path / "run"
    (run / "checkpoints").mkdir(parents=True)
    (run / "log.jsonl").write_text("")
    code = main(["train", "--out", str(run), "--max-actions", "1", *_set_flags(tiny_overrides())])
    assert code == 2


@pytest.mark.parametrize("method", ["grasp-only", "vpg", "dqn", "q-learning"])
def test_each_baseline_trains_from_the_same_code(tmp_path: Path, method: str) -> None:
    run = tmp_path / method
    argv = ["train", "--method", method, "--out", str(run), "--max-actions", "6", "--no-progress"]
    overrides = tiny_overrides(epsilon_start=1.0, epsilon_min=1.0)
    if method == "q-learning":  # it sets its own replay and batch (one transition at a time)
        overrides = {k: v for k, v in overrides.items() if k not in Q_LEARNING}
    assert main([*argv, *_set_flags(overrides)]) == 0
    records = [json.loads(line) for line in (run / "log.jsonl").read_text().splitlines()]
    assert [r["action"] for r in records] == list(range(1, 7))
    checkpoint = load_checkpoint(run / "checkpoints" / "latest.pt")
    assert checkpoint["method"] == method and f"--method {method}" in checkpoint["train_command"]
    assert ("target" in checkpoint["learner"]) == (method != "q-learning")
    if method == "q-learning":  # one update per transition whose target was known by the end
        assert checkpoint["learner"]["updates"] == checkpoint["updates"]["learned_through"] + 1 > 0
    # No attention in the VPG, DQN and Q-learning networks (baselines 2 and 3); grasp-only keeps ADQN's.
    has_attention = any("attention" in key for key in checkpoint["model_state"])
    assert has_attention == (method == "grasp-only")
    if method == "grasp-only":
        assert {r["primitive"] for r in records} == {"grasp"}
    for r in records:
        if r["primitive"] == "grasp":
            assert r["reward"] == (1.0 if r["success"] else 0.0)
        elif method == "vpg":
            assert r["reward"] in (0.0, 0.5)  # VPG's reward: 0.5 when the push changed the scene


def _completed(run: Path, config: TrainConfig) -> list[tuple[int, float, Heightmaps]]:
    """(slot, stored bootstrap value, s') of every completed, non-terminal transition, oldest first."""
    replay = ReplayBuffer(run / "replay", config.replay_capacity)
    out = []
    for slot in replay.slots_oldest_first():
        rec = replay.batch(np.array([slot]))
        if rec.done[0] or rec.next_obs_id[0] < 0:
            continue
        obs = replay.observation(int(rec.next_obs_id[0]))
        after = Heightmaps(color=obs.color, valid=obs.valid, depth=obs.depth, spec=config.heightmap)
        out.append((int(slot), float(rec.next_max_q[0]), after))
    return out


def _value(learner: QLearner, after: Heightmaps, network: str, primitives: tuple[str, ...]) -> float:
    q = learner.q_maps(after, network=network)
    return state_value(q.shift_q, q.grasp_q, after.depth, primitives=primitives)


@pytest.mark.parametrize("method", ["adqn", "grasp-only"])
def test_the_stored_bootstrap_is_the_best_action_the_policy_may_take(tmp_path: Path, method: str) -> None:
    # No updates, so the online net that stored each value is the one in the checkpoint.
    overrides = tiny_overrides(updates_per_action=0)
    run = tmp_path / method
    argv = ["train", "--method", method, "--out", str(run), "--max-actions", "5", "--no-progress"]
    assert main([*argv, *_set_flags(overrides)]) == 0
    config = make_train_config("cpu", method, **overrides)
    learner = QLearner(config.network, config)
    checkpoint = load_checkpoint(run / "checkpoints" / "latest.pt")
    learner.online.load_state_dict(checkpoint["model_state"])
    precision = checkpoint["compute"]["precision"]
    assert learner.compute.precision == precision
    completed = _completed(run, config)
    assert completed
    gaps = []
    for _, stored, after in completed:
        q = learner.q_maps(after)
        scale = float(max(np.abs(q.shift_q).max(), np.abs(q.grasp_q).max()))
        # The run computed its value from the float32 depth image, this one from the replay's copy.
        tolerance = q_tolerance(precision, scale, stored_depth=True)
        assert stored == pytest.approx(_value(learner, after, "online", config.primitives), abs=tolerance)
        gaps.append(float(max(q.shift_q.max(), q.grasp_q.max())) - stored - tolerance)
    # Cells the policy never picks hold larger, untrained values: the restriction is doing something.
    assert max(gaps) > 0


def test_target_bootstrap_recomputes_sampled_values_with_the_target_net(tmp_path: Path) -> None:
    # Every ready transition is sampled by every update, and the target net never syncs.
    overrides = tiny_overrides(bootstrap="target", batch_size=64, target_sync_every=10_000)
    run = tmp_path / "target"
    argv = ["train", "--out", str(run), "--max-actions", "5", "--no-progress"]
    assert main([*argv, *_set_flags(overrides)]) == 0
    config = make_train_config("cpu", "adqn", **overrides)
    learner = QLearner(config.network, config)  # same seed: the target net the run kept
    precision = load_checkpoint(run / "checkpoints" / "latest.pt")["compute"]["precision"]
    completed = _completed(run, config)
    # The newest was completed after the last update, from the online net.
    refreshed = completed[:-1]
    assert refreshed
    for _, stored, after in refreshed:
        # The run recomputed these from the replay too: only the forward's rounding separates them.
        q = learner.q_maps(after, network="target")
        tolerance = q_tolerance(precision, float(max(np.abs(q.shift_q).max(), np.abs(q.grasp_q).max())))
        assert stored == pytest.approx(_value(learner, after, "target", config.primitives), abs=tolerance)


def test_snapshots_keep_the_model_along_the_run(tmp_path: Path) -> None:
    overrides = tiny_overrides(checkpoint_every=2, snapshot_every=4)
    run = tmp_path / "run"
    argv = ["train", "--out", str(run), "--no-progress", *_set_flags(overrides)]
    # Zero actions keeps the untrained network: the baseline a learning curve starts from.
    assert main([*argv, "--max-actions", "0"]) == 0
    assert main([*argv, "--max-actions", "6", "--resume"]) == 0
    kept = sorted(p.name for p in (run / "checkpoints").glob("actions-*.pt"))
    assert kept == ["actions-000000.pt", "actions-000004.pt"]
    snapshot = load_model(run / "checkpoints" / "actions-000004.pt")
    assert snapshot.meta["actions"] == 4 and "learner" not in snapshot.meta
    untrained = load_model(run / "checkpoints" / "actions-000000.pt")
    assert untrained.meta["actions"] == 0
    trained_state = snapshot.network.state_dict()
    assert any(not torch.equal(v, trained_state[k]) for k, v in untrained.network.state_dict().items()), (
        "the snapshot after 4 actions should hold updated weights"
    )


def test_a_run_saved_before_a_config_field_existed_resumes_with_its_default(tmp_path: Path) -> None:
    run = tmp_path / "run"
    argv = ["train", "--out", str(run), "--no-progress", *_set_flags(tiny_overrides())]
    assert main([*argv, "--max-actions", "2"]) == 0
    config_path = run / "config.json"
    saved = json.loads(config_path.read_text())
    del saved["snapshot_every"]
    config_path.write_text(json.dumps(saved))
    assert main([*argv, "--max-actions", "3", "--resume"]) == 0
    assert _actions(run / "log.jsonl") == [1, 2, 3]


def test_snapshots_must_fall_on_checkpoints() -> None:
    with pytest.raises(ValueError, match="multiple of checkpoint_every"):
        make_train_config("cpu", "adqn", checkpoint_every=25, snapshot_every=30)
