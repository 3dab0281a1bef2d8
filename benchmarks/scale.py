"""Scaling training out on Ray: actions per hour in-process vs 1 vs 2 cell actors, learner updates per
second, and how many actors one learner can feed.

Three runs of the same preset from scratch, one after another in this process (the actors on one local
Ray): the in-process loop (one cell, acting and learning in turn), then the actor-learner with 1 and with
2 actors. Each run's rate counts its stored actions after the first ``--warmup`` ones, from the time each
was acted (log.jsonl's ``stamp`` in-process, ``acted_stamp`` for actors), so process start-up is left out.
The ratios to the in-process rate are what to read; the machine's other load moves every figure.

The learner's capacity is then measured alone: ``--updates`` learning steps on the in-process run's replay
with nothing else of ours running. An actor-learner keeps the in-process replay ratio (one learning step,
``updates_per_action`` updates, per stored action), so one learner feeds
``updates per second / (updates_per_action x one actor's actions per second)`` actors before the actors
must wait for it. A GPU learner's figure needs a GPU: the script says so where torch sees none.

Usage: python benchmarks/scale.py [--preset cpu] [--actions 24] [--warmup 4] [--updates 10]
       [--set KEY=JSON ...]
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time
from pathlib import Path
from typing import Any

import torch

from adqn.cpu import read_cpu_info
from adqn.distributed.config import FleetConfig
from adqn.distributed.engine import local_cpus, ray_session
from adqn.distributed.learner import ActorLearner
from adqn.rl.config import TrainConfig, make_train_config
from adqn.rl.env_factory import training_env
from adqn.rl.trainer import Trainer

FLAGS_OF_NOTE = ("avx2", "avx512f", "avx512_bf16", "amx_bf16", "amx_int8")


def _log(run: Path) -> list[dict[str, Any]]:
    return [json.loads(line) for line in (run / "log.jsonl").read_text().splitlines() if line.strip()]


def actions_per_hour(run: Path, *, warmup: int, stamp: str) -> float:
    """Stored actions per hour after each actor's first ``warmup``, from when they were acted."""
    seen: dict[int, int] = {}
    stamps = []
    for record in _log(run):
        actor = int(record.get("actor", 0))
        seen[actor] = seen.get(actor, 0) + 1
        if seen[actor] > warmup:
            stamps.append(float(record[stamp]))
    stamps.sort()
    if len(stamps) < 2 or stamps[-1] <= stamps[0]:
        raise ValueError(f"{run}: too few actions past the warm-up to time; raise --actions")
    return 3600 * (len(stamps) - 1) / (stamps[-1] - stamps[0])


def in_process(config: TrainConfig, run: Path, actions: int) -> Trainer:
    """The in-process loop for ``actions`` actions (its trainer is kept, to time the learner after)."""
    env = training_env(config)
    try:
        trainer = Trainer(config, run, env)
        trainer.run(actions, progress=False)
    finally:
        env.close()
    return trainer


def learner_updates_per_second(trainer: Trainer, steps: int) -> float:
    """Updates per second of the preset's learner alone, on the replay ``trainer`` filled."""
    before = trainer.learner.updates
    started = time.perf_counter()
    for _ in range(steps):
        trainer.updates.learn()
    done = trainer.learner.updates - before
    if done == 0:
        raise ValueError("no update ran: the replay holds fewer ready transitions than min_replay")
    return done / (time.perf_counter() - started)


def main() -> None:
    """Run the three trainings and the learner alone; print a Markdown table and the projection."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--preset", default="cpu")
    parser.add_argument("--actions", type=int, default=24)
    parser.add_argument("--warmup", type=int, default=4)
    parser.add_argument("--updates", type=int, default=10)
    parser.add_argument("--set", action="append", default=[], metavar="KEY=JSON")
    args = parser.parse_args()
    overrides = {k: json.loads(v) for k, _, v in (item.partition("=") for item in args.set)}
    config = make_train_config(args.preset, "adqn", **overrides)
    cpu = read_cpu_info()
    flags = [f for f in FLAGS_OF_NOTE if f in cpu.flags]
    print(f"CPU {cpu.model}, {local_cpus()} cores for this process; flags: {', '.join(flags) or 'none'}")
    print(f"load average before: {', '.join(f'{x:.1f}' for x in os.getloadavg())}")
    print(f"preset {args.preset}, {args.actions} actions per run, rates past {args.warmup} per actor\n")

    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        trainer = in_process(config, root / "in-process", args.actions)
        rates = {"in-process": actions_per_hour(root / "in-process", warmup=args.warmup, stamp="stamp")}
        achieved: dict[str, float] = {}
        with ray_session("benchmarks/scale.py") as ray:
            for actors in (1, 2):
                name = f"{actors} actor{'s' * (actors > 1)}"
                learner = ActorLearner(config, root / name, FleetConfig(actors=actors))
                summary = learner.run(args.actions, progress=False, ray=ray)
                rates[name] = actions_per_hour(root / name, warmup=args.warmup, stamp="acted_stamp")
                achieved[name] = float(summary["updates_per_second"])
        capacity = learner_updates_per_second(trainer, args.updates)

    print("| run | actions per hour | ratio to in-process | learner updates/s in the run |")
    print("|---|---|---|---|")
    for name, rate in rates.items():
        run_updates = f"{achieved[name]:.2f}" if name in achieved else "(acts and learns in turn)"
        print(f"| {name} | {rate:.0f} | {rate / rates['in-process']:.2f} | {run_updates} |")
    per_actor = rates["1 actor"] / 3600
    feeds = capacity / (config.updates_per_action * per_actor)
    print(
        f"\nlearner alone: {capacity:.2f} updates/s ({config.updates_per_action} per action, batch "
        f"{config.batch_size}); one actor acts {per_actor:.3f} actions/s"
    )
    print(f"one CPU learner ({cpu.model}) can feed about {feeds:.1f} actors at the in-process replay ratio")
    if torch.cuda.is_available():
        print("a GPU is present: run the learner's update on it to project a GPU learner")
    else:
        print("GPU learner: not measured (torch sees no CUDA device on this machine)")


if __name__ == "__main__":
    main()
