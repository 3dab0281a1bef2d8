"""`adqn export`: a trained checkpoint to ONNX with its model card, verified against torch; or a precision
variant (int8, fp16) of a checkpoint or an fp32 ONNX model, behind the parity gate."""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

from adqn.cli.args import existing_file, model_source


def register(subparsers: Any) -> None:
    """Add the ``export`` subcommand."""
    parser: argparse.ArgumentParser = subparsers.add_parser(
        "export",
        help="export a checkpoint to ONNX with a model card",
        description="Export a training checkpoint (a .pt file or a run directory) to ONNX (opset 17) and "
        "write the model card NAME.json beside it. The export verifies itself: ONNX and torch Q maps must "
        "agree within 1e-4 and give the same top-1 action on every verification state, "
        "or nothing is written. --precision int8 or fp16 writes a variant (from a checkpoint, or from an "
        "fp32 .onnx with its card) only if it passes the parity gate on held-out training-split "
        "observations: the same top-1 action on >= 95 %% of them and top-1 Q within 0.02 of fp32.",
    )
    parser.add_argument(
        "checkpoint",
        type=model_source,
        help="checkpoint .pt or run directory (uses checkpoints/latest.pt); for --precision int8/fp16 also "
        "an fp32 .onnx with its card",
    )
    parser.add_argument(
        "--precision", choices=("fp32", "fp16", "int8"), default="fp32", help="what to write (default fp32)"
    )
    parser.add_argument(
        "--held-out",
        type=int,
        default=200,
        help="int8/fp16: held-out observations for the parity gate, recorded or the first of --held-out-data "
        "(default 200)",
    )
    parser.add_argument(
        "--calibration",
        type=int,
        default=64,
        help="int8: calibration observations, recorded or the first of --calibration-data (default 64; other "
        "seeds than the held-out ones)",
    )
    parser.add_argument(
        "--held-out-data", type=existing_file, default=None, help="recorded held-out observations (.npz)"
    )
    parser.add_argument(
        "--calibration-data",
        type=existing_file,
        default=None,
        help="recorded calibration observations (.npz)",
    )
    parser.add_argument("--out", type=Path, required=True, help="ONNX file to write, e.g. models/adqn.onnx")
    parser.add_argument("--verify-states", type=int, default=50, help="states to verify the export on")
    parser.add_argument(
        "--evaluation",
        type=existing_file,
        default=None,
        help="results.json of an `adqn eval` of this same model file, to record in the card",
    )
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Export, record the model's own evaluation results when given, and print the card's summary."""
    from adqn.cli.main import UserError

    # Checked before torch is imported: a usage error answers at once.
    if args.precision == "fp32" and args.checkpoint.suffix == ".onnx":
        raise UserError(
            f"argument checkpoint: {args.checkpoint} is an ONNX model (fp32), not a training checkpoint: "
            "give a run folder or a .pt checkpoint, or --precision int8/fp16 for a variant of it"
        )
    from adqn.inference.export import export_checkpoint
    from adqn.inference.model_card import EvaluationMismatchError, card_evaluation, card_path

    results = None
    if args.evaluation is not None:
        try:
            results = json.loads(args.evaluation.read_text())
        except (OSError, json.JSONDecodeError) as err:
            raise UserError(f"--evaluation {args.evaluation}: not a readable results.json ({err})") from err
    if args.precision != "fp32":
        return _export_variant(args)
    card = export_checkpoint(args.checkpoint, args.out, verify_states=args.verify_states)
    print(f"wrote {args.out} and its model card (sha256 {card.onnx_sha256[:12]}...)")
    if results is not None:
        try:
            evaluation = card_evaluation(results, card.onnx_sha256)
        except EvaluationMismatchError as err:
            raise UserError(
                f"--evaluation {args.evaluation}: {err}; the model was exported without it"
            ) from err
        card.model_copy(update={"evaluation": evaluation}).save(card_path(args.out))
        print(f"recorded the evaluation of {args.evaluation} in the card")
    return 0


def _export_variant(args: argparse.Namespace) -> int:
    """Record (or read) the observations, make the variant, refuse it with its figures if it fails."""
    from adqn.cli.main import UserError
    from adqn.inference.model_card import load_model_card
    from adqn.inference.observations import (
        CALIBRATION_SEED,
        HELD_OUT_SEED,
        ObservationSet,
        load_observations,
        record_observations,
    )
    from adqn.inference.parity import ParityError
    from adqn.inference.predictor import load_checkpoint
    from adqn.inference.variants import export_checkpoint_variant, export_variant

    for flag, count in (("--held-out", args.held_out), ("--calibration", args.calibration)):
        if count < 1:
            raise UserError(f"{flag} {count}: record at least one observation")
    from_onnx = args.checkpoint.suffix == ".onnx"
    spec = (
        load_model_card(args.checkpoint).heightmap_spec
        if from_onnx
        else load_checkpoint(args.checkpoint).spec
    )

    def observations(data: Path | None, count: int, seed: int, purpose: str) -> ObservationSet:
        if data is not None:
            # The first `count` of a longer recording: its order is its seed order.
            return load_observations(data).head(count)
        print(f"recording {count} {purpose} observations (training split, seeds from {seed})")
        return record_observations(count, seed, "train", spec=spec, purpose=purpose)

    held_out = observations(args.held_out_data, args.held_out, HELD_OUT_SEED, "held-out")
    calibration = None
    if args.precision == "int8":
        calibration = observations(args.calibration_data, args.calibration, CALIBRATION_SEED, "calibration")
    make = export_variant if from_onnx else export_checkpoint_variant
    try:
        card = make(
            args.checkpoint, args.out, precision=args.precision, held_out=held_out, calibration=calibration
        )
    except ParityError as err:
        raise UserError(f"{err}; nothing was written") from err
    except ValueError as err:
        raise UserError(f"{args.out}: {err}") from err
    assert card.parity is not None
    gate = card.parity
    print(
        f"wrote {args.out} ({args.precision}) and its card: top-1 agreement {gate.top1_agreement:.1%}, "
        f"top-1 Q within {gate.max_top1_q_diff:.4f} on {gate.observations} held-out observations"
    )
    return 0
