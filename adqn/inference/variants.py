"""Precision variants of an exported model: int8 (static QDQ) and fp16 weights, each behind the parity gate.

A variant is made from an fp32 ONNX model with its card, and is judged against an fp32 reference: the
torch network when the export starts from a checkpoint, else the fp32 ONNX itself, whose card records
that it matched torch at its own export. Nothing is written unless the variant passes the gate.
"""

from __future__ import annotations

import datetime
import shutil
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import Literal

import numpy as np
import onnx
import torch

from adqn.cpu import CpuInfo, read_cpu_info
from adqn.inference.model_card import ModelCard, card_path, load_model_card, sha256_of
from adqn.inference.observations import ObservationSet
from adqn.inference.parity import LIVE_OBSERVATIONS, Top1, best_actions, compare, enforce, write_live_check
from adqn.inference.predictor import (
    BasePredictor,
    ModelMismatchError,
    Predictor,
    TorchPredictor,
    load_checkpoint,
)
from adqn.model.qmaps import compute_q_maps
from adqn.perception.heightmap import Heightmaps

VariantPrecision = Literal["fp16", "int8"]
# CPUs whose int8 dot products accumulate without saturating; elsewhere weights use 7 bits (reduce_range).
VNNI_FLAGS = ("avx512_vnni", "avx_vnni", "amx_int8")


def rotated_batches(observations: ObservationSet, card: ModelCard) -> Iterator[dict[str, np.ndarray]]:
    """The network inputs of each observation (all rotations in one batch), built by the shared pipeline."""
    for heightmaps in observations.heightmaps:
        yield _rotated_inputs(heightmaps, card)


def _rotated_inputs(heightmaps: Heightmaps, card: ModelCard) -> dict[str, np.ndarray]:
    captured: dict[str, np.ndarray] = {}

    def capture(color: torch.Tensor, depth: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        # The pipeline's own rotation and padding, so calibration sees exactly what inference feeds.
        captured["color"], captured["depth"] = color.numpy().copy(), depth.numpy().copy()
        zeros = torch.zeros(color.shape[0], 1, *color.shape[2:])
        return zeros, zeros

    compute_q_maps(
        capture,
        heightmaps,
        num_rotations=card.num_rotations,
        padded_size=card.padded_size,
        rotate=card.rotate,
    )
    return captured


def quantize_int8(source: Path, out: Path, calibration: ObservationSet, *, cpu: CpuInfo | None = None) -> str:
    """Statically quantise ``source`` to QDQ int8 at ``out``, calibrated on ``calibration``.

    Per-channel int8 weights, uint8 activations with min/max ranges. Returns one line describing the
    calibration, for the card.
    """
    from onnxruntime.quantization import CalibrationDataReader, QuantFormat, QuantType, quantize_static

    card = load_model_card(source)
    flags = (cpu or read_cpu_info()).flags
    # Without VNNI the u8 x s8 products of AVX2 can saturate in 16 bits; 7-bit weights avoid it, and
    # stay correct (if a little coarser) on the VNNI/AMX machines that may later run the same file.
    reduce_range = not any(flag in flags for flag in VNNI_FLAGS)

    class Reader(CalibrationDataReader):  # type: ignore[misc]
        def __init__(self) -> None:
            self._batches = rotated_batches(calibration, card)

        def get_next(self) -> dict[str, np.ndarray] | None:
            return next(self._batches, None)

    quantize_static(
        str(source),
        str(out),
        Reader(),
        quant_format=QuantFormat.QDQ,
        per_channel=True,
        reduce_range=reduce_range,
        activation_type=QuantType.QUInt8,
        weight_type=QuantType.QInt8,
        # The min/max calibrator adds ReduceMin/ReduceMax outputs, so each batch keeps only its ranges.
    )
    weights = "7-bit (reduce_range: no VNNI on the exporting CPU)" if reduce_range else "8-bit"
    return f"static QDQ, per-channel {weights} weights, uint8 min/max activations; {calibration.origin()}"


def fp16_weights(source: Path, out: Path) -> None:
    """Store the weights of ``source`` in fp16 (half the download), cast back to fp32 inside the graph.

    Computation stays fp32, so the variant runs on every CPU and runtime; onnxruntime and OpenVINO fold
    the casts when they load the model.
    """
    model = onnx.load(str(source))
    graph = model.graph
    casts = []
    for init in graph.initializer:
        if init.data_type != onnx.TensorProto.FLOAT or int(np.prod(init.dims)) < 16:
            continue
        values = onnx.numpy_helper.to_array(init).astype(np.float16)
        half_name = f"{init.name}__fp16"
        init.CopyFrom(onnx.numpy_helper.from_array(values, half_name))
        casts.append(onnx.helper.make_node("Cast", [half_name], [half_name[: -len("__fp16")]], to=1))
    nodes = [*casts, *graph.node]
    del graph.node[:]
    graph.node.extend(nodes)
    onnx.checker.check_model(model)
    onnx.save(model, str(out))


def export_variant(
    source: Path,
    out: Path,
    *,
    precision: VariantPrecision,
    held_out: ObservationSet,
    calibration: ObservationSet | None = None,
    reference: BasePredictor | None = None,
    reference_name: str | None = None,
    threads: int | None = None,
) -> ModelCard:
    """Make the ``precision`` variant of the fp32 model ``source`` at ``out``, gated on ``held_out``.

    Args:
        source: an fp32 .onnx with its card.
        out: the variant's .onnx; its card (.json) and live-check observations (.parity.npz) go beside it.
        precision: "int8" (needs ``calibration``) or "fp16".
        held_out: observations the gate is measured on (never the calibration ones).
        calibration: int8 only: observations the activation ranges come from.
        reference: the fp32 reference (the torch network); the fp32 ONNX ``source`` when None.
        reference_name: how the card names ``reference``.
        threads: intra-op threads for the runs.

    Returns:
        The variant's card, as written.

    Raises:
        ParityError: if the variant fails the gate (nothing is written).
        ModelMismatchError: if ``source`` is not an fp32 model or its file is not its card's.
        ValueError: for int8 without calibration observations, or calibration seeds among held-out ones.
    """
    source_card = _check_request(source, out, precision=precision, held_out=held_out, calibration=calibration)
    with tempfile.TemporaryDirectory(prefix="adqn-variant-", dir=out.parent) as scratch:
        staged = Path(scratch) / out.name
        how = None
        if precision == "int8":
            assert calibration is not None
            how = quantize_int8(source, staged, calibration)
        else:
            fp16_weights(source, staged)
        card = _variant_card(source_card, staged, precision=precision, calibration=how)
        card.save(card_path(staged))
        if reference is None:
            reference, reference_name = _onnx_reference(source, source_card, threads)
        candidate = Predictor(staged, threads=threads, backend="int8" if precision == "int8" else "ort")
        ref_best = best_actions(reference, held_out.heightmaps)
        cand_best = best_actions(candidate, held_out.heightmaps)
        report = compare(
            cand_best,
            ref_best,
            origin=f"held-out (other seeds than the calibration): {held_out.origin()}",
            reference_name=reference_name or "fp32 reference",
            candidate_name=f"{out.name} on {candidate.backend.describe()}",
        )
        enforce(report, what=f"{out.name} ({precision})")
        live, live_answers = _live_subset(held_out, cand_best, ref_best)
        card = card.model_copy(
            update={"parity": report, "live_check": write_live_check(live, live_answers, staged)}
        )
        return _publish(card, staged, out)


def _publish(card: ModelCard, staged: Path, out: Path) -> ModelCard:
    """Move a variant that passed its gate, its card and its live-check file from scratch to ``out``."""
    card.save(card_path(staged))
    for file in (staged, card_path(staged), staged.with_suffix(".parity.npz")):
        shutil.move(str(file), out.parent / file.name)
    return card


def _onnx_reference(source: Path, card: ModelCard, threads: int | None) -> tuple[Predictor, str]:
    """The fp32 ONNX in onnxruntime as the reference, named with how it matched torch at its export."""
    check = card.export_check
    matched = "" if check is None else f", which matched torch within {check.max_abs_diff:.2g}"
    return Predictor(
        source, threads=threads
    ), f"fp32 ONNX {card.model_id} in onnxruntime{matched} at its export"


def _check_request(
    source: Path, out: Path, *, precision: str, held_out: ObservationSet, calibration: ObservationSet | None
) -> ModelCard:
    """The source's card, once the request is known to make sense (see :func:`export_variant`)."""
    source_card = load_model_card(source)
    if source_card.precision != "fp32" or sha256_of(source) != source_card.onnx_sha256:
        raise ModelMismatchError(f"{source} must be an fp32 model matching its card to make a variant from")
    if precision == "int8":
        if calibration is None:
            raise ValueError("an int8 variant needs calibration observations")
        overlap = set(calibration.seeds) & set(held_out.seeds)
        if overlap:
            raise ValueError(f"calibration and held-out observations share seeds {sorted(overlap)[:5]}")
    if out.suffix != ".onnx" or out.resolve() == source.resolve():
        raise ValueError(f"the variant must go to a new .onnx file, got {out}")
    return source_card


def _live_subset(
    held_out: ObservationSet, candidate: list[Top1], reference: list[Top1]
) -> tuple[ObservationSet, list[Top1]]:
    """The first held-out observations where the variant agreed: a server re-running them must agree too."""
    chosen = [i for i, (c, r) in enumerate(zip(candidate, reference, strict=True)) if c.key == r.key]
    chosen = chosen[:LIVE_OBSERVATIONS]
    subset = ObservationSet(
        [held_out.heightmaps[i] for i in chosen], [held_out.seeds[i] for i in chosen], dict(held_out.meta)
    )
    return subset, [reference[i] for i in chosen]


def _variant_card(source: ModelCard, staged: Path, *, precision: str, calibration: str | None) -> ModelCard:
    return source.model_copy(
        update={
            "name": staged.stem,
            "onnx_file": staged.name,
            "onnx_sha256": sha256_of(staged),
            "precision": precision,
            "source": source.model_id,
            "calibration": calibration,
            "parity": None,
            "live_check": None,
            "exported_at": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
        }
    )


def export_checkpoint_variant(
    checkpoint_path: Path,
    out: Path,
    *,
    precision: VariantPrecision,
    held_out: ObservationSet,
    calibration: ObservationSet | None = None,
    threads: int | None = None,
) -> ModelCard:
    """The ``precision`` variant of a training checkpoint, gated against its fp32 torch network.

    The fp32 ONNX is exported (and verified against torch) in a scratch folder first; only the variant
    is written. See :func:`export_variant` for the arguments and errors.
    """
    from adqn.inference.export import export_checkpoint

    checkpoint = load_checkpoint(checkpoint_path)
    out.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="adqn-fp32-", dir=out.parent) as scratch:
        fp32 = Path(scratch) / f"{out.stem}-fp32.onnx"
        export_checkpoint(checkpoint_path, fp32)
        return export_variant(
            fp32,
            out,
            precision=precision,
            held_out=held_out,
            calibration=calibration,
            reference=TorchPredictor(checkpoint.network, checkpoint.spec, config=checkpoint.config),
            reference_name=f"fp32 torch eager, checkpoint {checkpoint.path.name}",
            threads=threads,
        )
