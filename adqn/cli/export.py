"""`adqn export`: a trained checkpoint to ONNX with its model card, verified against torch."""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

from adqn.cli.args import checkpoint_source, existing_file


def register(subparsers: Any) -> None:
    """Add the ``export`` subcommand."""
    parser: argparse.ArgumentParser = subparsers.add_parser(
        "export",
        help="export a checkpoint to ONNX with a model card",
        description="Export a training checkpoint (a .pt file or a run directory) to ONNX (opset 17) and "
        "write the model card NAME.json beside it. The export verifies itself: ONNX and torch Q maps must "
        "agree within 1e-4 and give the same top-1 action on every verification state, "
        "or nothing is written.",
    )
    parser.add_argument(
        "checkpoint",
        type=checkpoint_source,
        help="checkpoint .pt or run directory (uses checkpoints/latest.pt)",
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
    from adqn.inference.export import export_checkpoint
    from adqn.inference.model_card import EvaluationMismatchError, card_evaluation, card_path

    results = None
    if args.evaluation is not None:
        try:
            results = json.loads(args.evaluation.read_text())
        except (OSError, json.JSONDecodeError) as err:
            raise UserError(f"--evaluation {args.evaluation}: not a readable results.json ({err})") from err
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
