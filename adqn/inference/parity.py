"""The parity gate: a variant (int8, fp16, another runtime) must give the fp32 model's answers.

Measured on held-out recorded observations (:mod:`adqn.inference.observations`): the variant's best
action must be the reference's on at least 95 % of them, and its best action's Q value within 0.02 of
the reference's best on every one. Export refuses a variant that fails (nothing is written) and records
the figures in the card; the server re-checks the card's figures and re-runs a few shipped observations
(the live check) before it serves a variant.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from adqn.inference.model_card import LiveCheck, ModelCard, ParityReport, sha256_of
from adqn.inference.observations import ObservationSet, load_observations, save_observations
from adqn.inference.predictor import BasePredictor
from adqn.perception.heightmap import Heightmaps

MIN_AGREEMENT = 0.95
MAX_Q_DIFF = 0.02
LIVE_OBSERVATIONS = 4
LIVE_MIN_AGREEMENT = 0.75


class ParityError(ValueError):
    """A variant does not reproduce the fp32 reference's answers well enough to be served."""


@dataclass(frozen=True)
class Top1:
    """The best action of one observation, as the gate compares it."""

    primitive: str
    rotation: int
    row: int
    col: int
    q: float

    @property
    def key(self) -> tuple[str, int, int, int]:
        """What must be equal for two best actions to agree: primitive, rotation and pixel."""
        return (self.primitive, self.rotation, self.row, self.col)


def best_actions(predictor: BasePredictor, heightmaps: Sequence[Heightmaps]) -> list[Top1]:
    """The top-1 action (both primitives allowed) of every observation."""
    best = []
    for state in heightmaps:
        action = predictor.predict_heightmaps(state, top_k=1).actions[0]
        best.append(Top1(str(action.primitive.value), action.rotation, action.row, action.col, action.score))
    return best


def compare(
    candidate: Sequence[Top1],
    reference: Sequence[Top1],
    *,
    origin: str,
    reference_name: str,
    candidate_name: str,
    min_agreement: float = MIN_AGREEMENT,
    max_q_diff: float = MAX_Q_DIFF,
) -> ParityReport:
    """The gate's figures for two lists of best actions over the same observations."""
    if len(candidate) != len(reference) or not reference:
        raise ValueError(
            f"parity needs the same non-zero count of answers, got {len(candidate)}/{len(reference)}"
        )
    agree = np.mean([c.key == r.key for c, r in zip(candidate, reference, strict=True)])
    diffs = np.abs([c.q - r.q for c, r in zip(candidate, reference, strict=True)])
    agreement, worst = float(agree), float(diffs.max())
    return ParityReport(
        observations=len(reference),
        origin=origin,
        reference=reference_name,
        candidate=candidate_name,
        top1_agreement=agreement,
        max_top1_q_diff=worst,
        mean_top1_q_diff=float(diffs.mean()),
        min_agreement=min_agreement,
        max_q_diff=max_q_diff,
        passed=agreement >= min_agreement and worst <= max_q_diff,
    )


def measure_parity(
    candidate: BasePredictor,
    reference: BasePredictor,
    observations: ObservationSet,
    *,
    reference_name: str,
    candidate_name: str,
    reference_best: Sequence[Top1] | None = None,
) -> ParityReport:
    """Run both predictors over the observations and compare their best actions.

    Args:
        candidate: the variant under test.
        reference: the fp32 reference (torch, or the fp32 ONNX verified against torch at its export).
        observations: held-out recorded observations.
        reference_name: how the card names the reference.
        candidate_name: how the card names the variant (backend and file).
        reference_best: the reference's answers when already computed (they cost most of the time).
    """
    ref = (
        list(reference_best)
        if reference_best is not None
        else best_actions(reference, observations.heightmaps)
    )
    return compare(
        best_actions(candidate, observations.heightmaps),
        ref,
        origin=f"held-out: {observations.origin()}",
        reference_name=reference_name,
        candidate_name=candidate_name,
    )


def enforce(report: ParityReport, *, what: str) -> None:
    """Refuse a variant that failed the gate, with its numbers.

    Raises:
        ParityError: if ``report.passed`` is false.
    """
    if report.passed:
        return
    raise ParityError(
        f"{what} fails the parity gate on {report.observations} observations: top-1 agreement "
        f"{report.top1_agreement:.1%} (needs >= {report.min_agreement:.0%}), top-1 Q differs by up to "
        f"{report.max_top1_q_diff:.4f} (allowed {report.max_q_diff}) against {report.reference}"
    )


def write_live_check(
    observations: ObservationSet, reference_best: Sequence[Top1], model_path: Path
) -> LiveCheck:
    """Ship a few held-out observations with the reference's best actions beside ``model_path``."""
    path = model_path.with_suffix(".parity.npz")
    meta = {**observations.meta, "reference_top1": [vars(t) for t in reference_best]}
    save_observations(ObservationSet(observations.heightmaps, observations.seeds, meta), path)
    return LiveCheck(file=path.name, sha256=sha256_of(path), observations=len(observations))


def check_at_start(predictor: BasePredictor, card: ModelCard, model_path: Path) -> ParityReport | None:
    """The server's gate for a variant: its card's recorded gate, then the live check re-run here.

    Re-measuring 200 observations would take minutes, so the server trusts the card's figures (the card
    and the file are tied by the sha256 the predictor checked) and re-runs the few shipped observations on
    this machine's backend, which catches a runtime or CPU that computes the variant differently.

    Returns:
        The live check's figures, or None for an fp32 model (nothing to check).

    Raises:
        ParityError: if the card records a failed gate, lacks one, or the live check fails.
    """
    if card.precision == "fp32" and card.parity is None:
        return None
    what = f"{model_path.name} ({card.precision})"
    if card.parity is None or card.live_check is None:
        raise ParityError(f"{what} has no parity gate in its card: export it with `adqn export --precision`")
    enforce(card.parity, what=what)
    live_path = model_path.with_name(card.live_check.file)
    if not live_path.is_file() or sha256_of(live_path) != card.live_check.sha256:
        raise ParityError(f"{what}: its live-check file {live_path.name} is missing or not the card's")
    shipped = load_observations(live_path)
    reference = [Top1(**t) for t in shipped.meta["reference_top1"]]
    report = compare(
        best_actions(predictor, shipped.heightmaps),
        reference,
        origin=f"live check: {shipped.origin()}",
        reference_name=card.parity.reference,
        candidate_name=what,
        # The shipped observations are ones the variant agreed on at export; another runtime may flip one
        # near-tie, two flips in four mean it computes the variant differently.
        min_agreement=LIVE_MIN_AGREEMENT,
    )
    enforce(report, what=f"{what} (live check)")
    return report
