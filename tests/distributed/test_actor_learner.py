"""Actor-learner training on a local Ray: every action is accounted for, a killed actor is replaced."""

from __future__ import annotations

import os
import signal
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np
import pytest

from adqn.distributed.config import FleetConfig
from adqn.distributed.fleet import Event, Reported
from adqn.distributed.learner import ActorLearner
from adqn.model.checkpoint import load_checkpoint
from adqn.progress import Progress
from adqn.rl.config import make_train_config
from adqn.rl.replay import ReplayBuffer
from tests.distributed.conftest import read_log
from tests.rl.conftest import tiny_overrides

pytestmark = pytest.mark.slow


def _balanced(ledger: dict[str, Any]) -> bool:
    return bool(ledger["acted"] == ledger["stored"] + sum(ledger["discarded"].values()))


def test_two_actors_bring_every_action_to_the_learner(ray_cluster: ModuleType, tmp_path: Path) -> None:
    config = make_train_config("cpu", "adqn", **tiny_overrides())
    run = tmp_path / "run"
    learner = ActorLearner(config, run, FleetConfig(actors=2, publish_every=2))
    summary = learner.run(40, progress=False, ray=ray_cluster)

    ledger = summary["ledger"]
    assert summary["actions"] == ledger["stored"] == 40
    # The learner's count of acted actions is the actors' own, and each is stored or discarded for a reason.
    assert ledger["acted"] == summary["actors_acted"] >= 40
    assert _balanced(ledger)
    assert set(ledger["discarded"]) <= {"run-ended", "past-limit"}
    assert summary["updates"] > 0

    records = ReplayBuffer(run / "replay", config.replay_capacity).records()
    assert records["step"].tolist() == list(range(40))
    # Whole episodes arrive: every stored transition has its s' or is terminal, and its observations load.
    assert not np.isnan(records["next_max_q"]).any()
    assert (records["done"] | (records["next_obs_id"] >= 0)).all()
    replay = ReplayBuffer(run / "replay", config.replay_capacity)
    assert len(replay.batch(replay.slots_oldest_first()).indices) == 40

    log = read_log(run / "log.jsonl")
    assert [r["action"] for r in log] == list(range(1, 41))
    assert {r["actor"] for r in log} == {0, 1}
    for r in log:
        assert r["staleness"] == r["learner_updates"] - r["policy_version"] >= 0
    assert load_checkpoint(run / "checkpoints" / "latest.pt")["distributed"]["ledger"] == ledger


class _KillsAnActor(ActorLearner):
    """Kills (SIGKILL) the process of the first actor that reports an episode two actions in."""

    killed: int | None = None

    def _take(self, event: Event, max_actions: int, bar: Progress) -> None:
        super()._take(event, max_actions, bar)
        if self.killed is None and isinstance(event, Reported) and event.report.episode_actions >= 2:
            self.killed = event.report.pid
            os.kill(event.report.pid, signal.SIGKILL)


def test_an_actor_killed_mid_episode_is_replaced_and_the_run_completes(
    ray_cluster: ModuleType, tmp_path: Path
) -> None:
    config = make_train_config("cpu", "adqn", **tiny_overrides())
    learner = _KillsAnActor(config, tmp_path / "run", FleetConfig(actors=2, publish_every=2))
    summary = learner.run(12, progress=False, ray=ray_cluster)

    assert learner.killed is not None
    assert summary["actor_restarts"] == 1
    assert summary["actions"] == 12
    ledger = summary["ledger"]
    # Its unfinished episode, and only that, is lost.
    assert ledger["discarded"]["actor-died"] >= 2
    assert _balanced(ledger)
    assert [r["action"] for r in read_log(tmp_path / "run" / "log.jsonl")] == list(range(1, 13))


def test_epsilon_spreads_across_actors_as_in_ape_x() -> None:
    fleet = FleetConfig(actors=8, epsilon_alpha=7.0)
    spread = [fleet.actor_epsilon(i, 0.4) for i in range(8)]
    assert spread[0] == pytest.approx(0.4) and spread[-1] == pytest.approx(0.4**8)
    assert spread == sorted(spread, reverse=True)
    assert FleetConfig(actors=8).actor_epsilon(5, 0.3) == 0.3


def test_vanilla_q_learning_is_refused_with_actors(tmp_path: Path) -> None:
    config = make_train_config(
        "cpu", "q-learning", **tiny_overrides(replay_capacity=2, batch_size=1, min_replay=1)
    )
    with pytest.raises(ValueError, match="--actors 0"):
        ActorLearner(config, tmp_path / "run", FleetConfig(actors=2))
