"""`adqn eval`: the paper's test protocol and Table 2 for any trained model and the scripted baselines."""

from __future__ import annotations

import argparse
import contextlib
import enum
import os
import shlex
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any, cast

from adqn.cli.args import existing_dir, model_source, require_rerun
from adqn.cli.eval_options import SUITES, add_parallel_arguments, add_suite_arguments
from adqn.cli.main import UserError

SCRIPTED = ("random", "heuristic", "oracle-grasp", "oracle-shift")
# The suites of their own committed folder: the folder's name in adqn.eval.cases and the command building it.
BUILT_SUITES = {
    "packed": ("PACKED_CASES_DIR", "python -m adqn.eval.build_packed"),
    "unseen": ("UNSEEN_CASES_DIR", "python -m adqn.eval.build_unseen"),
}


def method_arg(value: str) -> str:
    """A ``--method`` value: a scripted baseline, or NAME=PATH of a model (the path checked now)."""
    if value in SCRIPTED or "=" not in value:
        return value  # an unknown name is refused by parse_methods, with the same words
    name, _, path = value.partition("=")
    if not name or not path:
        raise argparse.ArgumentTypeError(
            f"{value!r}: use random, heuristic, or NAME=PATH for a trained model"
        )
    model_source(path)
    return value


def model_arg(value: str) -> str:
    """A ``--model`` value, ``PATH`` or ``NAME=PATH``; the path must be a model (checked now)."""
    name, sep, path = value.partition("=")
    if sep and not name:
        raise argparse.ArgumentTypeError(f"{value!r}: expected PATH or NAME=PATH")
    model_source(path if sep else value)
    return value


class VpgCases(enum.Enum):
    """The value of a bare ``--vpg-cases``. Not a string, so argparse does not turn it into a Path and no
    DIR typed on the command line equals it; the folder is looked up in run() so that registering the
    subcommand does not import the simulator."""

    BUNDLED = "the cases shipped with adqn"


def register(subparsers: Any) -> None:
    """Add the ``eval`` subcommand."""
    parser: argparse.ArgumentParser = subparsers.add_parser(
        "eval",
        help="benchmark models and baselines on the 30 test cases (Table 2)",
        description="Run the paper's test protocol: every method on the 30 committed test cases (147 "
        "unseen objects), 10 runs each, at most 2 x m actions per run, epsilon 0 and no learning. Writes "
        "report.md (Table 2, VPG's metrics, per case), results.json, metrics.csv, per_case.csv, runs.jsonl, "
        "methods.png and strip.png under --out.",
    )
    parser.add_argument(
        "--method",
        action="append",
        type=method_arg,
        default=[],
        metavar="METHOD",
        help="a scripted baseline (random, heuristic) or a trained one as NAME=PATH; repeatable",
    )
    parser.add_argument(
        "--model",
        action="append",
        type=model_arg,
        default=[],
        metavar="[NAME=]PATH",
        help="a model: an .onnx file (with its card), a checkpoint .pt or a run folder; repeatable",
    )
    parser.add_argument("--out", type=Path, required=True, help="folder for the report, e.g. runs/eval")
    parser.add_argument("--runs", type=int, default=10, help="runs per case (default 10, as in the paper)")
    add_parallel_arguments(parser)
    parser.add_argument(
        "--quick", action="store_true", help="a fixed subset for fast checks: 4 cases x 1 run"
    )
    parser.add_argument(
        "--cases",
        type=existing_dir,
        default=None,
        help="case folder (default: the committed cases): DIR/index.json lists the cases (name, file, kind, "
        "objects, seed, attempts; split test), one scene JSON per case beside it, and objects/ the object "
        'files the scenes name ({"urdf": PATH} or {"mesh": PATH}, relative to the scene, pinned by '
        "sha256); `adqn sim cases --objects DIR|FILE... --out DIR` builds one from your own objects",
    )
    parser.add_argument(
        "--vpg-cases",
        type=Path,
        nargs="?",
        const=VpgCases.BUNDLED,
        default=None,
        metavar="DIR",
        help="also run VPG's 11 hard cases (test-10-obj-*.txt), 3 x N actions per run, VPG's metrics; "
        "from DIR, or the cases shipped with adqn when DIR is left out",
    )
    parser.add_argument("--vpg-only", action="store_true", help="run only the VPG cases of --vpg-cases")
    add_suite_arguments(parser)
    parser.add_argument("--seed", type=int, default=0, help="base seed of the runs")
    parser.add_argument("--top-k", type=int, default=10, help="actions each agent ranks per step")
    parser.add_argument("--strip-cases", type=int, default=3, help="cases per method shown in strip.png")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.set_defaults(func=run)


def parse_methods(methods: list[str], models: list[str]) -> list[Any]:
    """``--method`` and ``--model`` values as AgentSpecs, in the order given (scripted ones first)."""
    from adqn.agents import AgentSpec

    specs = []
    for value in methods:
        if value in SCRIPTED:
            specs.append(AgentSpec.parse(value))
        elif "=" in value:
            models = [*models, value]
        else:
            raise UserError(f"--method {value!r}: use random, heuristic, or NAME=PATH for a trained model")
    for value in models:
        name, sep, path = value.partition("=")
        if not sep:
            path = name
            name = Path(path).stem if Path(path).suffix else Path(path).name
        if not name or not path:
            raise UserError(f"--model {value!r}: expected PATH or NAME=PATH")
        specs.append(AgentSpec(name=name, kind="model", model_path=Path(path)))
    if not specs:
        raise UserError("nothing to evaluate: give --method random/heuristic and/or --model [NAME=]PATH")
    return specs


def vpg_case_folder(value: Path | VpgCases | None) -> Path | None:
    """The folder ``--vpg-cases`` names: DIR as given, the shipped cases for a bare flag, None without it."""
    if value is VpgCases.BUNDLED:
        from adqn.eval.cases import VPG_CASES_DIR

        return VPG_CASES_DIR
    return None if value is None else Path(value)


def method_info(method: Any) -> dict[str, str]:
    """What results.json says about a method; a model file is named by its sha256 too, so a model card
    can tell whether these results are its own."""
    from adqn.inference.model_card import sha256_of

    info = {"name": method.name, "kind": method.kind, "model": str(method.model_path or "")}
    if method.model_path is not None and method.model_path.is_file():
        info["sha256"] = sha256_of(method.model_path)
    return info


def run(args: argparse.Namespace) -> int:
    """Check the inputs, run the protocol, write the report."""
    from adqn.eval.protocol import ProtocolConfig
    from adqn.eval.report import write_report
    from adqn.sim.perturb import PerturbationError, parse_perturbations
    from hardware.config import CellConfig

    if args.runs < 1 or args.workers < 1 or args.strip_cases < 0 or args.timing_repeats < 0:
        raise UserError(
            "--runs and --workers must be at least 1, --strip-cases and --timing-repeats at least 0"
        )
    _check_ray(args.ray_address)
    if args.from_runs and (args.record is not None or args.ray_address is not None):
        raise UserError("--from-runs reads runs already made: leave out --record and --ray-address")
    if args.record is not None:
        require_rerun("--record")
    args.vpg_cases = vpg_case_folder(args.vpg_cases)
    if args.vpg_only and args.vpg_cases is None:
        raise UserError("--vpg-only needs --vpg-cases (the shipped cases) or --vpg-cases DIR")
    # Every input is checked before the first run starts.
    methods = parse_methods(args.method, args.model)
    try:
        perturbation = parse_perturbations(args.perturb)
    except PerturbationError as err:  # a key given twice; each item was checked while parsing
        raise UserError(f"--perturb: {err}") from err
    cell = CellConfig()
    cases = _load_cases(args, cell)
    methods = _prepare(methods, cases)
    config = ProtocolConfig(
        runs=1 if args.quick else args.runs,
        seed=args.seed,
        top_k=args.top_k,
        strip_cases=args.strip_cases,
        threads=max(1, (os.cpu_count() or 1) // args.workers),
        perturbation=None if perturbation.is_neutral else perturbation,
        level_table=args.level_table,
        record=args.record,
    )
    inference, how = _time_inference(args, methods, cases, config, cell)
    start = time.perf_counter()
    outcomes = _outcomes(args, methods, cases, config, cell)
    wall = time.perf_counter() - start
    info = {**_run_info(args, config, methods, cases, wall), "inference_timing": how}
    figures = {name: t.seconds for name, t in inference.items()}
    files = write_report(
        outcomes, args.out, info=info, inference=figures, inference_how=str(how.get("method", ""))
    )
    _print_tables(outcomes, figures)
    print(f"{len(outcomes)} runs in {wall:.0f} s; wrote {len(files)} files to {args.out}")
    return 0


def _outcomes(
    args: argparse.Namespace, methods: list[Any], cases: list[Any], config: Any, cell: Any
) -> list[Any]:
    """The benchmark's runs: made now, or gathered from ``--from-runs`` folders."""
    from adqn.eval.protocol import evaluate
    from adqn.eval.recorded import RecordedRunsError, recorded_outcomes

    if args.from_runs:
        try:
            return recorded_outcomes(args.from_runs, methods, cases, config, cell=cell)
        except RecordedRunsError as err:
            raise UserError(f"--from-runs: {err}") from err
    with _runner(args.ray_address) as runner:
        return evaluate(
            methods,
            cases,
            config,
            cell=cell,
            workers=args.workers,
            progress=not args.no_progress,
            runner=runner,
        )


def _check_ray(address: str | None) -> None:
    """Refuse ``--ray-address`` without Ray installed, naming the extra, before any run starts."""
    if address is None:
        return
    from adqn.distributed.engine import MissingRayError, import_ray

    try:
        import_ray("--ray-address")
    except MissingRayError as err:
        raise UserError(str(err)) from err


@contextlib.contextmanager
def _runner(address: str | None) -> Iterator[Any]:
    """Where the runs execute: None (the protocol's local processes), or Ray tasks at ``address``."""
    if address is None:
        yield None
        return
    from adqn.distributed.engine import ray_session
    from adqn.distributed.evaluation import RayRuns

    with ray_session("--ray-address", address) as ray:
        yield RayRuns(ray)


def selected_suites(args: argparse.Namespace) -> list[str]:
    """The suites to run: ``--suite``'s, or without it the paper's (unless --vpg-only) and VPG's with
    --vpg-cases."""
    if args.suite is None:
        return ([] if args.vpg_only else ["paper"]) + ([] if args.vpg_cases is None else ["vpg"])
    if args.vpg_only:
        raise UserError("--vpg-only and --suite: give one of them (--suite vpg runs only VPG's cases)")
    return list(SUITES) if args.suite == "all" else [args.suite]


def suite_case_folder(suite: str) -> Path:
    """A suite's own folder (packed, unseen), refused with the command that builds it where it is not
    built."""
    from adqn.eval import cases

    attribute, builder = BUILT_SUITES[suite]
    folder: Path | None = getattr(cases, attribute, None)
    if folder is None or not (folder / cases.INDEX_FILE).is_file():
        raise UserError(
            f"--suite {suite}: the {suite} suite is not built; build it with `{builder}` "
            "or run a case folder with --suite paper --cases DIR"
        )
    return folder


def _load_cases(args: argparse.Namespace, cell: Any) -> list[Any]:
    """The cases of the selected suites, in suite order, checked against the cell's workspace."""
    from dataclasses import replace

    from adqn.eval.cases import (
        CASES_DIR,
        QUICK_CASES,
        QUICK_VPG_CASES,
        VPG_CASES_DIR,
        Suite,
        check_workspace,
        load_cases,
        load_vpg_cases,
    )

    cases = []
    for suite in selected_suites(args):
        if suite == "paper":
            cases += load_cases(args.cases or CASES_DIR, names=QUICK_CASES if args.quick else None)
        elif suite == "vpg":
            folder = args.vpg_cases or VPG_CASES_DIR
            cases += load_vpg_cases(folder, names=QUICK_VPG_CASES if args.quick else None)
        else:  # packed and unseen run the paper's protocol on their own cases, labelled as their suite
            own = load_cases(suite_case_folder(suite))
            label = cast(Suite, suite)
            cases += [replace(c, suite=label) for c in (own[:4] if args.quick else own)]
    check_workspace(cases, cell.workspace, table_height=cell.table_height)
    return cases


def _time_inference(
    args: argparse.Namespace, methods: list[Any], cases: list[Any], config: Any, cell: Any
) -> tuple[dict[str, Any], dict[str, object]]:
    """Each method's decision time, timed before any run starts (none with --timing-repeats 0)."""
    from adqn.eval.inference_timing import TimingConfig, time_inference

    if args.timing_repeats == 0:
        return {}, {"method": "measured during the runs (--timing-repeats 0)"}
    timing = TimingConfig(
        repeats=args.timing_repeats, seed=args.seed, threads=config.threads, top_k=args.top_k
    )
    return time_inference(methods, cases[0], timing, cell=cell)


def _prepare(methods: list[Any], cases: list[Any]) -> list[Any]:
    """The methods with what their model files say, a missing predictor as a usage error."""
    from adqn.agents import PredictorUnavailableError
    from adqn.eval.protocol import prepare_methods

    try:
        return prepare_methods(methods, cases)
    except PredictorUnavailableError as err:
        raise UserError(str(err)) from err


def _run_info(
    args: argparse.Namespace, config: Any, methods: list[Any], cases: list[Any], wall: float
) -> dict[str, Any]:
    """How the benchmark was run, for results.json."""
    from adqn.sim.perturb import Perturbation

    perturbed = config.perturbation or Perturbation()
    return {
        "command_line": shlex.join(["adqn", *sys.argv[1:]]),
        "arguments": {k: str(v) for k, v in vars(args).items() if k != "func"},
        "wall_time_s": wall,
        "workers": args.workers,
        "config": {
            **vars(config),
            "cameras": list(config.cameras),
            "perturbation": perturbed.changes(),
            "record": None if config.record is None else str(config.record),
        },
        "perturbation": perturbed.describe(),
        "methods": [method_info(m) for m in methods],
        "cases": [
            {"name": c.name, "suite": c.suite, "objects": c.objects, "limit": c.action_limit} for c in cases
        ],
    }


def _print_tables(outcomes: list[Any], inference: dict[str, float]) -> None:
    """One Table 2 per suite, and VPG's metrics for VPG's cases, on stdout."""
    from adqn.eval.report import SUITE_TITLES, summarize, table2_markdown, vpg_markdown

    results = summarize(outcomes, inference=inference)
    for suite in dict.fromkeys(r.suite for r in results):
        mine = [r for r in results if r.suite == suite]
        print(f"{SUITE_TITLES.get(suite, suite)}:\n")
        print(table2_markdown(mine, paper_column=suite == "paper"))
        if suite == "vpg":
            print(vpg_markdown(mine, published=True))
