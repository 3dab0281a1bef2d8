"""`adqn train`: deep Q-learning in the simulated cell, resumable across days."""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

from adqn.cli.main import UserError


def register(subparsers: Any) -> None:
    """Add the ``train`` subcommand."""
    parser: argparse.ArgumentParser = subparsers.add_parser(
        "train",
        help="train ADQN or a baseline by deep Q-learning in simulation",
        description="Train by deep Q-learning (the paper's Algorithm 1) in the simulated cell. "
        "Writes config.json, log.jsonl (one line per action), checkpoints/latest.pt, the replay buffer "
        "and curve.png under --out; --resume continues a stopped run.",
    )
    parser.add_argument("--preset", choices=["cpu", "paper"], default="cpu", help="hyper-parameter preset")
    parser.add_argument(
        "--method", choices=["adqn", "vpg", "grasp-only", "dqn"], default="adqn", help="method to train"
    )
    parser.add_argument("--out", type=Path, required=True, help="run directory, e.g. runs/adqn-cpu")
    parser.add_argument(
        "--max-actions",
        type=int,
        default=1500,
        help="stop after this many actions in total (0 keeps the untrained network as a snapshot)",
    )
    parser.add_argument("--resume", action="store_true", help="continue the run in --out")
    parser.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override a config field (JSON value), e.g. --set batch_size=4 --set episode.objects=8",
    )
    parser.add_argument("--seed", type=int, default=None, help="random seed (default: the preset's)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.set_defaults(func=run)


def parse_overrides(items: list[str]) -> dict[str, Any]:
    """``key=value`` strings (dotted keys for nested fields, JSON values) to a nested dict."""
    overrides: dict[str, Any] = {}
    for item in items:
        key, sep, raw = item.partition("=")
        if not sep or not key:
            raise UserError(f"--set expects KEY=VALUE, got {item!r}")
        try:
            value = json.loads(raw)
        except json.JSONDecodeError:
            value = raw  # a bare word is a string
        node = overrides
        *parents, leaf = key.split(".")
        for part in parents:
            node = node.setdefault(part, {})
        node[leaf] = value
    return overrides


def deep_merge(base: dict[str, Any], extra: dict[str, Any]) -> dict[str, Any]:
    """``base`` with ``extra`` written over it, nested mappings merged key by key."""
    merged = dict(base)
    for key, value in extra.items():
        if isinstance(value, dict) and isinstance(merged.get(key), dict):
            merged[key] = deep_merge(merged[key], value)
        else:
            merged[key] = value
    return merged


def run(args: argparse.Namespace) -> int:
    """Build the config, the environment and the trainer; train; report."""
    from adqn.rl.config import TrainConfig, make_train_config
    from adqn.rl.trainer import Trainer
    from adqn.sim.env import SimEnv
    from hardware.config import CellConfig

    if args.max_actions < 0:
        raise UserError("--max-actions must be 0 or more")
    overrides = parse_overrides(args.set)
    if args.seed is not None:
        overrides["seed"] = args.seed
    if args.resume:
        saved = args.out / "config.json"
        if not saved.exists():
            raise UserError(f"--resume: {args.out} holds no run (no config.json)")
        # The run's own config, with any --set applied on top (the trainer refuses real changes).
        config = TrainConfig.model_validate(deep_merge(json.loads(saved.read_text()), overrides))
        if (config.preset, config.method) != (args.preset, args.method):
            raise UserError(
                f"--resume: {args.out} was trained with --preset {config.preset} --method {config.method}"
            )
    else:
        config = make_train_config(args.preset, args.method, **overrides)
    env = SimEnv(
        CellConfig(),
        config.heightmap,
        cameras=config.cameras,
        split="train",
        seed=config.seed,
        carry_to_bin=not config.remove_picked_objects,
    )
    try:
        trainer = Trainer(config, args.out, env, resume=args.resume)
        summary = trainer.run(args.max_actions, progress=not args.no_progress)
    finally:
        env.close()
    print(json.dumps(summary, indent=2))
    return 0
