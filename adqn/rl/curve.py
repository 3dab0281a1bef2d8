"""Training curves (the paper's Figure 6: rolling grasp success against actions) as PNG, and the
per-block figures that say whether a run is learning: the greedy policy's grasp success apart from
exploration's, and how well the Q value of an executed grasp ranks its success (AUC).
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from matplotlib.figure import Figure


def read_log(path: Path) -> list[dict[str, object]]:
    """The action records of a run's JSONL log."""
    if not path.exists():
        return []
    return [json.loads(line) for line in path.read_text().splitlines() if line.strip()]


def rolling_grasp_success(
    records: list[dict[str, object]], window: int = 50, *, greedy_only: bool = False
) -> tuple[np.ndarray, np.ndarray]:
    """(action index, success rate of the last ``window`` grasps) at every grasp; ``greedy_only`` leaves
    out the grasps epsilon-greedy explored."""
    actions, outcomes = [], []
    for rec in records:
        if greedy_only and rec.get("explored", False):
            continue
        if rec.get("primitive") == "grasp":
            actions.append(int(rec["action"]))  # type: ignore[call-overload]
            outcomes.append(1.0 if rec.get("success") else 0.0)
    if not outcomes:
        return np.zeros(0), np.zeros(0)
    values = np.asarray(outcomes)
    cumsum = np.concatenate([[0.0], np.cumsum(values)])
    idx = np.arange(1, len(values) + 1)
    lo = np.maximum(0, idx - window)
    return np.asarray(actions), (cumsum[idx] - cumsum[lo]) / (idx - lo)


def plot_training_curves(runs: dict[str, Path], out: Path, *, window: int = 50) -> Path:
    """Plot rolling grasp success of one or more runs (label -> log path) into ``out`` (PNG)."""
    fig = training_curve_figure(runs, window=window)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out)
    import matplotlib.pyplot as plt

    plt.close(fig)
    return out


def training_curve_figure(runs: dict[str, Path], *, window: int = 50) -> Figure:
    """The figure of :func:`plot_training_curves`: a curve per run long enough for one, and for each run
    with fewer grasps than ``window`` a line of text saying so instead of an empty or misleading curve."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    # Constrained layout makes room for the legend below the axes, so it is never cut off the picture.
    fig, ax = plt.subplots(figsize=(7, 5), dpi=120, layout="constrained")
    notes = []
    for label, log_path in runs.items():
        records = read_log(log_path)
        x, y = rolling_grasp_success(records, window)
        if len(x) < window:
            notes.append(short_run_note(label, len(records), len(x), window))
            continue
        (line,) = ax.plot(x, 100 * y, label=f"{label}, all grasps")
        if any("explored" in rec for rec in records):
            x, y = rolling_grasp_success(records, window, greedy_only=True)
            ax.plot(x, 100 * y, "--", color=line.get_color(), label=f"{label}, greedy grasps only")
    ax.set_xlabel("training actions")
    ax.set_ylabel(f"grasp success, last {window} grasps (%)")
    ax.set_ylim(0, 100)
    ax.grid(alpha=0.3)
    if ax.lines:
        fig.legend(loc="outside lower center", ncol=2, fontsize="small")
    if notes:
        where = (0.02, 0.98, "left", "top") if ax.lines else (0.5, 0.5, "center", "center")
        ax.text(
            where[0],
            where[1],
            "\n".join(notes),
            transform=ax.transAxes,
            ha=where[2],
            va=where[3],
            fontsize="medium" if not ax.lines else "small",
        )
    return fig


def short_run_note(label: str, actions: int, grasps: int, window: int) -> str:
    """What the figure says of a run too short for a curve: ``adqn: 12 actions, 9 grasps: a curve needs
    at least 50 grasps``."""
    return f"{label}: {actions} actions, {grasps} grasps: a curve needs at least {window} grasps"


@dataclass(frozen=True)
class LearningBlock:
    """What one block of consecutive training actions shows.

    Attributes:
        first, last: the block's first and last action numbers.
        grasps, grasp_success: grasps and their success rate, exploration included.
        greedy_grasps, greedy_success: the same for the greedy policy's grasps (None in logs that do
            not say which actions were explored).
        shifts: shift actions.
        rewarded_shifts: shifts whose reward was positive (under the "enables-grasp" credit: shifts that
            made a grasp possible).
        packed: share of the block's actions taken in packed tray scenes (None in logs without scenes).
        q_auc: probability that a successful grasp had a higher Q than a failed one (0.5: Q says
            nothing about success; None without both outcomes).
        mean_q: mean Q of the executed grasps.
        epsilon: exploration rate at the block's end.
    """

    first: int
    last: int
    grasps: int
    grasp_success: float | None
    greedy_grasps: int | None
    greedy_success: float | None
    shifts: int
    rewarded_shifts: int
    packed: float | None
    q_auc: float | None
    mean_q: float | None
    epsilon: float


def ranking_auc(positives: Sequence[float], negatives: Sequence[float]) -> float | None:
    """P(a positive scores above a negative), ties counting half (the Mann-Whitney U statistic)."""
    if not positives or not negatives:
        return None
    pos, neg = np.asarray(positives)[:, None], np.asarray(negatives)[None, :]
    return float(((pos > neg).sum() + 0.5 * (pos == neg).sum()) / (pos.size * neg.size))


def learning_blocks(records: Sequence[dict[str, object]], block: int = 250) -> list[LearningBlock]:
    """The run's actions in blocks of ``block``, each summarised as a :class:`LearningBlock`."""
    if block < 1:
        raise ValueError(f"block must be at least 1 action, got {block}")
    blocks = []
    for start in range(0, len(records), block):
        chunk = records[start : start + block]
        grasps = [r for r in chunk if r.get("primitive") == "grasp"]
        shifts = [r for r in chunk if r.get("primitive") == "shift"]
        knows = all("explored" in r for r in chunk)
        greedy = [r for r in grasps if not r.get("explored", False)] if knows else None
        q_ok = [float(r["q"]) for r in grasps if r.get("success")]  # type: ignore[arg-type]
        q_bad = [float(r["q"]) for r in grasps if not r.get("success")]  # type: ignore[arg-type]
        blocks.append(
            LearningBlock(
                first=int(chunk[0]["action"]),  # type: ignore[call-overload]
                last=int(chunk[-1]["action"]),  # type: ignore[call-overload]
                grasps=len(grasps),
                grasp_success=_rate(grasps),
                greedy_grasps=None if greedy is None else len(greedy),
                greedy_success=None if greedy is None else _rate(greedy),
                shifts=len(shifts),
                rewarded_shifts=sum(1 for r in shifts if _reward(r) > 0),
                packed=(
                    sum(1 for r in chunk if r.get("scene") == "packed") / len(chunk)
                    if all("scene" in r for r in chunk)
                    else None
                ),
                q_auc=ranking_auc(q_ok, q_bad),
                mean_q=float(np.mean(q_ok + q_bad)) if grasps else None,
                epsilon=float(chunk[-1].get("epsilon", 0.0)),  # type: ignore[arg-type]
            )
        )
    return blocks


def _reward(record: dict[str, object]) -> float:
    value = record.get("reward", 0.0)
    return float(value) if isinstance(value, int | float) else 0.0


def _rate(grasps: Sequence[dict[str, object]]) -> float | None:
    return sum(1 for r in grasps if r.get("success")) / len(grasps) if grasps else None
