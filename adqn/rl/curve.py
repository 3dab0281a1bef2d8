"""Training curves (the paper's Figure 6: rolling grasp success against actions) as PNG."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np


def read_log(path: Path) -> list[dict[str, object]]:
    """The action records of a run's JSONL log."""
    if not path.exists():
        return []
    return [json.loads(line) for line in path.read_text().splitlines() if line.strip()]


def rolling_grasp_success(
    records: list[dict[str, object]], window: int = 50
) -> tuple[np.ndarray, np.ndarray]:
    """(action index, success rate of the last ``window`` grasps) at every grasp."""
    actions, outcomes = [], []
    for rec in records:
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
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4), dpi=120)
    for label, log_path in runs.items():
        x, y = rolling_grasp_success(read_log(log_path), window)
        if len(x):
            ax.plot(x, 100 * y, label=label)
    ax.set_xlabel("training actions")
    ax.set_ylabel(f"grasp success, last {window} grasps (%)")
    ax.set_ylim(0, 100)
    ax.grid(alpha=0.3)
    if runs:
        ax.legend(loc="upper left")
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out)
    plt.close(fig)
    return out
