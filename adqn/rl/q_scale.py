"""Whether the shift and grasp heads speak on one scale: their best Q per observation, over a run.

The policy shifts when the shift head's best admissible Q beats the grasp head's, so a drift of one head's
scale against the other's changes the policy without any change in what either head ranks. The training
log records both heads' best admissible Q at every observation (``best_shift_q``, ``best_grasp_q``; older
logs only the unrestricted maxima ``max_shift_q``, ``max_grasp_q``, which are used then and labelled so).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from matplotlib.figure import Figure

HEADS = ("shift", "grasp")


def head_values(records: Sequence[dict[str, object]]) -> tuple[dict[str, np.ndarray], str]:
    """Per head, the best Q of each logged observation, and which field the values came from."""
    field = "best" if records and all("best_grasp_q" in r for r in records) else "max"
    values = {head: np.array([float(r[f"{field}_{head}_q"]) for r in records]) for head in HEADS}  # type: ignore[arg-type]
    return values, field


def q_scale_figure(runs: dict[str, Sequence[dict[str, object]]], *, stretches: int = 3) -> Figure:
    """Histograms of both heads' best Q, one row per run and one column per stretch of its actions."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(
        len(runs),
        stretches,
        figsize=(3.2 * stretches, 2.6 * len(runs)),
        dpi=110,
        squeeze=False,
        layout="constrained",
    )
    for row, (label, records) in enumerate(runs.items()):
        values, field = head_values(records)
        bounds = np.linspace(0, len(records), stretches + 1).astype(int)
        finite = np.concatenate([v[np.isfinite(v)] for v in values.values()])
        bins = np.linspace(finite.min(), finite.max(), 30) if finite.size else 10
        for col in range(stretches):
            ax = axes[row, col]
            lo, hi = bounds[col], bounds[col + 1]
            for head in HEADS:
                ax.hist(values[head][lo:hi], bins=bins, alpha=0.55, label=f"{head} head")
            ax.set_title(f"{label}: actions {lo + 1}-{hi}", fontsize="small")
            ax.set_xlabel(f"{field} Q per observation", fontsize="small")
        axes[row, 0].legend(fontsize="x-small")
    return fig


def plot_q_scale(runs: dict[str, Sequence[dict[str, object]]], out: Path, *, stretches: int = 3) -> Path:
    """Write :func:`q_scale_figure` to ``out`` (PNG)."""
    import matplotlib.pyplot as plt

    fig = q_scale_figure(runs, stretches=stretches)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out)
    plt.close(fig)
    return out
