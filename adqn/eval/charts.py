"""The benchmark's bar chart: each method's shares and picks per hour, one chart per suite."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from adqn.eval.metrics import MethodMetrics


def bar_chart(
    results: Sequence[MethodMetrics], hourly_std: Sequence[float], path: Path, *, title: str
) -> Path:
    """Bars of success rate, grasp efficiency and VPG completion, and picks per hour (± ``hourly_std``),
    per method."""
    import matplotlib

    matplotlib.use("Agg")  # files only, no display
    import matplotlib.pyplot as plt

    names = [r.method for r in results]
    x = np.arange(len(names))
    fig, (left, right) = plt.subplots(1, 2, figsize=(4 + 1.6 * len(names), 4), constrained_layout=True)
    shares = (
        ("success rate", [r.success_rate for r in results]),
        ("grasp efficiency", [r.grasp_efficiency for r in results]),
        ("VPG completion", [r.vpg_completion for r in results]),
    )
    width = 0.8 / len(shares)
    for i, (label, values) in enumerate(shares):
        left.bar(x + (i - 1) * width, [100 * v for v in values], width, label=label)
    left.set_xticks(x, names)
    left.set_ylim(0, 120)  # headroom for the legend above 100 %
    left.set_yticks(range(0, 101, 20))
    left.set_ylabel("%")
    left.legend(loc="upper center", ncol=3, fontsize="x-small")
    right.bar(x, [r.picks_per_hour for r in results], 0.6, yerr=list(hourly_std))
    right.set_xticks(x, names)
    right.set_ylabel("successful picks per hour")
    fig.suptitle(title)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path
