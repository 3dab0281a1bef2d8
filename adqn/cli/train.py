"""`adqn train`: deep Q-learning in the simulated cell, resumable across days."""

from __future__ import annotations

import argparse
import difflib
import json
import sys
import typing
from pathlib import Path
from typing import TYPE_CHECKING, Any

from adqn.cli.args import require_rerun
from adqn.cli.main import UserError

if TYPE_CHECKING:
    from adqn.rl.config import TrainConfig


def register(subparsers: Any) -> None:
    """Add the ``train`` subcommand."""
    parser: argparse.ArgumentParser = subparsers.add_parser(
        "train",
        help="train ADQN or a baseline by deep Q-learning in simulation",
        description="Train by deep Q-learning (the paper's Algorithm 1) in the simulated cell. "
        "Writes config.json, log.jsonl (one line per action), checkpoints/latest.pt, the replay buffer "
        "and curve.png under --out; --resume continues a stopped run.",
    )
    parser.add_argument(
        "--preset",
        choices=["cpu", "fast", "paper"],
        default="cpu",
        help="hyper-parameter preset (fast: the cpu preset with the trunks run once per state)",
    )
    parser.add_argument(
        "--method",
        choices=["adqn", "vpg", "grasp-only", "dqn", "q-learning"],
        default="adqn",
        help="method to train",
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
    parser.add_argument(
        "--record-every",
        type=int,
        default=0,
        metavar="N",
        help="write every N-th episode as a Rerun recording under OUT/recordings (needs the view extra; "
        "`adqn view` opens it); 0: none",
    )
    _add_actor_arguments(parser)
    parser.set_defaults(func=run)


def _add_actor_arguments(parser: argparse.ArgumentParser) -> None:
    """``--actors``, ``--ray-address`` and how the actors explore and get weights."""
    parser.add_argument(
        "--actors",
        type=int,
        default=0,
        help="cell actors on Ray feeding one learner (Ape-X style; needs the distributed extra); 0 trains "
        "in this process, one cell, as before",
    )
    parser.add_argument(
        "--ray-address",
        default=None,
        metavar="ADDR",
        help="join the Ray cluster at ADDR (e.g. auto, or HEAD:6379) instead of starting a local Ray",
    )
    parser.add_argument(
        "--publish-every", type=int, default=10, help="learner updates between weights sent to the actors"
    )
    parser.add_argument(
        "--epsilon-spread",
        type=float,
        default=0.0,
        metavar="ALPHA",
        help="actor i of N explores with eps ** (1 + ALPHA i / (N - 1)) (Ape-X used 7); 0: every actor "
        "follows the run's schedule",
    )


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
    """Check the run folder and the config, build the environment and the trainer; train; report."""
    if args.max_actions < 0:
        raise UserError("--max-actions must be 0 or more")
    check_actor_options(args)
    check_recording(args)
    # The run folder is checked before anything heavy is imported: a wrong --out answers at once.
    check_run_dir(args.out, resume=args.resume)
    config = build_config(args)
    if args.resume:
        check_unfinished(args.out, config, args.max_actions)

    if args.actors:
        return run_actors(args, config)
    from adqn.rl.env_factory import training_env
    from adqn.rl.trainer import Trainer

    env = training_env(config)
    try:
        trainer = Trainer(config, args.out, env, resume=args.resume, record_every=args.record_every)
        summary = trainer.run(args.max_actions, progress=not args.no_progress)
    finally:
        env.close()
    print(json.dumps(summary, indent=2))
    return 0


def check_recording(args: argparse.Namespace) -> None:
    """Refuse ``--record-every`` that cannot work before training starts (not at the first episode).

    Raises:
        UserError: for a negative N, with ``--actors``, or without rerun-sdk.
    """
    if args.record_every == 0:
        return
    if args.record_every < 0:
        raise UserError("--record-every must be 0 (no recordings) or N >= 1 (every N-th episode)")
    if args.actors:
        raise UserError("--record-every records the in-process cell: leave out --actors to record episodes")
    require_rerun("--record-every")


def check_actor_options(args: argparse.Namespace) -> None:
    """Refuse actor options that cannot work, and ``--actors`` without Ray, before anything is loaded.

    Raises:
        UserError: naming the option, or the extra that installs Ray.
    """
    if args.actors < 0:
        raise UserError("--actors must be 0 (train in this process) or more")
    if args.actors == 0:
        if args.ray_address is not None:
            raise UserError("--ray-address needs --actors N: the in-process loop runs no Ray")
        return
    if args.publish_every < 1 or args.epsilon_spread < 0:
        raise UserError("--publish-every must be at least 1 and --epsilon-spread at least 0")
    from adqn.distributed.engine import MissingRayError, import_ray

    try:
        import_ray("--actors")
    except MissingRayError as err:
        raise UserError(str(err)) from err


def run_actors(args: argparse.Namespace, config: TrainConfig) -> int:
    """Train with ``--actors`` cell actors on Ray (started here, or joined at ``--ray-address``)."""
    from adqn.distributed.config import FleetConfig
    from adqn.distributed.engine import LOCAL, ClusterLostError, local_cpus, ray_session
    from adqn.distributed.learner import ActorLearner

    # On this machine alone, more actors than cores share them: each asks for its share, so all can start.
    local = args.ray_address in (None, LOCAL)
    fleet = FleetConfig(
        actors=args.actors,
        publish_every=args.publish_every,
        epsilon_alpha=args.epsilon_spread,
        actor_cpus=min(1.0, local_cpus() / args.actors) if local else 1.0,
    )
    # Built before Ray starts: a wrong run folder or config answers at once.
    trainer = ActorLearner(config, args.out, fleet, resume=args.resume)
    try:
        with ray_session("--actors", args.ray_address) as ray:
            summary = trainer.run(args.max_actions, progress=not args.no_progress, ray=ray)
    except ClusterLostError as err:
        print(f"adqn train: {err}", file=sys.stderr)
        return 1
    print(json.dumps(summary, indent=2))
    return 0


def check_run_dir(out: Path, *, resume: bool) -> None:
    """Refuse an ``--out`` that is a file, a run without ``--resume``, or a folder of something else.

    Raises:
        UserError: saying what the folder is and what to pass instead.
    """
    if out.is_file():
        raise UserError(f"--out {out} is a file: give a folder for the run, e.g. runs/adqn-cpu")
    is_run = (out / "config.json").is_file()
    if resume:
        if not out.is_dir():
            raise UserError(
                f"--resume: there is no run at {out} (no such folder); drop --resume to start one"
            )
        if not is_run:
            raise UserError(f"--resume: {out} holds no run (no config.json); give the folder of a run")
        return
    if is_run or (out / "log.jsonl").exists() or (out / "checkpoints").exists():
        raise UserError(
            f"--out {out} already holds a training run: pass --resume to continue it, or choose another --out"
        )
    if out.is_dir() and any(out.iterdir()):
        raise UserError(
            f"--out {out} is a folder that is not a training run: choose a new or empty folder "
            "(or --resume with the folder of a run)"
        )


def build_config(args: argparse.Namespace) -> TrainConfig:
    """The run's config: the preset's with ``--set`` and ``--seed`` over it, or on ``--resume`` the
    run's own config.json with them over it (the trainer refuses real changes).

    Raises:
        UserError: for an unknown key or a bad value (naming the key, the value and what is allowed), or a
            resumed run of another preset or method.
    """
    from pydantic import ValidationError

    from adqn.rl.config import TrainConfig, make_train_config

    overrides = parse_overrides(args.set)
    if args.seed is not None:
        overrides["seed"] = args.seed
    try:
        if not args.resume:
            return make_train_config(args.preset, args.method, **overrides)
        saved = json.loads((args.out / "config.json").read_text())
        config = TrainConfig.model_validate(deep_merge(saved, overrides))
    except ValidationError as err:
        raise UserError(describe_config_error(err, overrides)) from err
    if (config.preset, config.method) != (args.preset, args.method):
        raise UserError(
            f"--resume: {args.out} was trained with --preset {config.preset} --method {config.method}; "
            "pass the same"
        )
    return config


def describe_config_error(err: Any, overrides: dict[str, Any]) -> str:
    """A pydantic validation error of a TrainConfig as one line about the ``--set`` keys concerned."""
    from adqn.rl.config import TrainConfig

    problems = []
    for error in err.errors():
        key = ".".join(str(part) for part in error["loc"])
        if error["type"] == "extra_forbidden":
            close = difflib.get_close_matches(key, config_keys(TrainConfig), n=1)
            hint = f" (did you mean {close[0]}?)" if close else ""
            problems.append(f"--set {key}: no such config key{hint}")
        elif key:
            problems.append(f"--set {key}={json.dumps(error.get('input'))}: {error['msg']}")
        else:
            problems.append(f"--set {_set_items(overrides)}: {error['msg'].removeprefix('Value error, ')}")
    if any(e["type"] == "extra_forbidden" for e in err.errors()):
        problems.append(f"valid keys: {grouped_keys(TrainConfig)}")
    return "; ".join(problems)


def config_keys(model: Any, prefix: str = "") -> list[str]:
    """Every ``--set`` key of a pydantic model, nested models as dotted keys."""
    keys = []
    for name, field in model.model_fields.items():
        nested = _nested_model(field.annotation)
        if nested is None:
            keys.append(prefix + name)
        else:
            keys += config_keys(nested, f"{prefix}{name}.")
    return keys


def grouped_keys(model: Any) -> str:
    """The ``--set`` keys of a model, each nested model's as ``name.{a, b}``: one readable line."""
    parts = []
    for name, field in model.model_fields.items():
        nested = _nested_model(field.annotation)
        parts.append(name if nested is None else f"{name}.{{{', '.join(config_keys(nested))}}}")
    return ", ".join(parts)


def check_unfinished(out: Path, config: TrainConfig, max_actions: int) -> None:
    """Refuse to resume a run that has already reached ``--max-actions`` or its episode limit.

    Raises:
        UserError: saying how far the run got and how to extend it.
    """
    from adqn.model.checkpoint import CHECKPOINT_NAME, load_checkpoint

    path = out / "checkpoints" / CHECKPOINT_NAME
    if not path.is_file():
        raise UserError(
            f"--resume: {out} has no checkpoint yet (the run stopped before its first, "
            f"every {config.checkpoint_every} actions): start it afresh in a new --out"
        )
    # Memory-mapped: only the counters are read, not the network and optimiser tensors.
    state = load_checkpoint(path, mmap=True).get("state", {})
    actions, episodes = int(state.get("actions", 0)), int(state.get("episodes", 0))
    if actions >= max_actions:
        raise UserError(
            f"--resume: {out} is finished: it has {actions} actions and --max-actions is {max_actions}; "
            f"pass a larger --max-actions to extend it, e.g. --max-actions {actions + max(max_actions, 500)}"
        )
    if episodes > config.max_episodes:
        raise UserError(
            f"--resume: {out} is finished: it has run {episodes} episodes, past its max_episodes "
            f"({config.max_episodes}), which a resumed run cannot change; start a new run to train longer"
        )


def _nested_model(annotation: Any) -> Any:
    from pydantic import BaseModel

    for candidate in (annotation, *typing.get_args(annotation)):
        if isinstance(candidate, type) and issubclass(candidate, BaseModel):
            return candidate
    return None


def _set_items(overrides: dict[str, Any]) -> str:
    return " ".join(f"{k}={json.dumps(v)}" for k, v in overrides.items()) or "(preset values)"
