"""Pictures of a pick-loop run: every cycle's phases as a stacked bar, and picks per hour over cell time.

Both are drawn from the :class:`~adqn.pickloop.timeline.Timeline` alone, on the cell timeline
(``t_cell``: the sum of the phases, the clock picks per hour are computed on), never on wall time.
"""

from __future__ import annotations

from pathlib import Path
from types import ModuleType
from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from adqn.pickloop.timeline import Outcome, Timeline

if TYPE_CHECKING:
    from matplotlib.figure import Figure

FIGURE_DPI = 100
TIMELINE_SIZE = (10.0, 5.5)  # inches; the bar height shrinks as cycles are added
RATE_SIZE = (8.0, 4.5)
TIME_AXIS = "t_cell, s (cell timeline: motions and gripper on the cell's clock, capture and compute as timed)"


class FigurePaths(NamedTuple):
    """Where :func:`write_figures` put the two pictures."""

    timeline: Path
    rate: Path


def figure_paths(report: Path) -> FigurePaths:
    """The pictures' paths beside a report: ``NAME-timeline.png`` and ``NAME-rate.png``."""
    report = Path(report)
    return FigurePaths(
        timeline=report.with_name(f"{report.stem}-timeline.png"),
        rate=report.with_name(f"{report.stem}-rate.png"),
    )


def write_figures(timeline: Timeline, report: Path, *, title: str = "") -> FigurePaths:
    """Draw both pictures of ``timeline`` beside ``report`` (see :func:`figure_paths`).

    Args:
        timeline: the run's cycles.
        report: the JSON report path the pictures are named after.
        title: prefix of both titles (e.g. the decider's name).

    Returns:
        The two paths written.

    Raises:
        ValueError: if the timeline has no cycle.
    """
    paths = figure_paths(report)
    plot_timeline(timeline, paths.timeline, title=title)
    plot_rate(timeline, paths.rate, title=title)
    return paths


def _pyplot() -> ModuleType:
    import matplotlib

    matplotlib.use("Agg")  # files only, no display
    import matplotlib.pyplot as plt

    return plt


def plot_timeline(timeline: Timeline, path: Path, *, title: str = "") -> Path:
    """Horizontal stacked bars, one per cycle, one colour per phase, the outcome at each bar's end.

    Raises:
        ValueError: if the timeline has no cycle.
    """
    if not timeline.cycles:
        raise ValueError("the timeline has no cycle to draw")
    plt = _pyplot()
    names = list(timeline.phase_totals())  # first-seen order: the order a cycle runs them
    cmap = plt.get_cmap("tab20")
    colours = {name: cmap(i % cmap.N) for i, name in enumerate(names)}
    fig, ax = plt.subplots(figsize=TIMELINE_SIZE, dpi=FIGURE_DPI)
    drawn: set[str] = set()
    longest = max(cycle.duration for cycle in timeline.cycles)
    for cycle in timeline.cycles:
        # Bars where the phases ran: a pipelined cycle's capture and compute start before its first motion.
        origin = min((phase.start or 0.0) for phase in cycle.phases) if cycle.phases else 0.0
        right = 0.0
        for phase in cycle.phases:
            label = phase.name if phase.name not in drawn else None
            drawn.add(phase.name)
            left = (phase.start or 0.0) - origin
            ax.barh(
                cycle.index, phase.duration, left=left, height=0.7, color=colours[phase.name], label=label
            )
            right = max(right, left + phase.duration)
        ax.text(right + 0.01 * longest, cycle.index, cycle.outcome.value, va="center", fontsize="x-small")
    ax.set_yticks([cycle.index for cycle in timeline.cycles])
    ax.tick_params(axis="y", labelsize="x-small")
    ax.invert_yaxis()  # first cycle on top, like a log
    ax.set_ylabel("cycle")
    ax.set_xlabel(TIME_AXIS, fontsize="small")
    # Room on the right for the outcome labels and the legend, which stays inside the axes.
    ax.set_xlim(0.0, longest * 1.45)
    ax.grid(axis="x", alpha=0.3)
    ax.legend(loc="lower right", fontsize="x-small", ncol=2, title="phase", title_fontsize="small")
    ax.set_title(_title(title, f"phases of each cycle ({len(timeline.cycles)} cycles)"))
    return _save(fig, path, plt)


class RateCurve(NamedTuple):
    """Picks per hour after each cycle, on the serial and the executed (``pipelined``) cell timeline."""

    t_cell: np.ndarray
    t_pipelined: np.ndarray
    picks: np.ndarray
    serial_per_hour: np.ndarray
    pipelined_per_hour: np.ndarray


def rate_curve(timeline: Timeline) -> RateCurve:
    """Cumulative picks and picks per hour at the end of every cycle (0 picks/h before any time)."""
    serial = np.cumsum([cycle.duration for cycle in timeline.cycles])
    pipelined = np.asarray(timeline.ends, dtype=np.float64)  # as executed: overlaps included
    picks = np.cumsum([cycle.outcome is Outcome.PICKED for cycle in timeline.cycles])

    def per_hour(seconds: np.ndarray) -> np.ndarray:
        with np.errstate(divide="ignore", invalid="ignore"):
            return np.where(seconds > 0, picks / seconds * 3600.0, 0.0)

    return RateCurve(serial, pipelined, picks, per_hour(serial), per_hour(pipelined))


def rate_between_cycles(ends: np.ndarray, picks: np.ndarray, *, samples: int = 24) -> np.ndarray:
    """Picks per hour so far, ``picks(t) / t x 3600``, sampled densely: it falls as 1/t between picks.

    A pick counts at the end of its cycle.

    Args:
        ends: cell time at the end of each cycle, s (increasing).
        picks: cumulative picks at the end of each cycle.
        samples: points per cycle.

    Returns:
        An N x 2 array of (t, picks per hour) from t = 0.
    """
    points = [(0.0, 0.0)]
    start, before = 0.0, 0
    for end, after in zip(ends, picks, strict=True):
        for t in np.linspace(start, end, samples)[1:]:
            count = after if t >= end else before
            points.append((float(t), count / t * 3600.0 if t > 0 else 0.0))
        start, before = float(end), int(after)
    return np.asarray(points)


def plot_rate(timeline: Timeline, path: Path, *, title: str = "") -> Path:
    """Cumulative picks per hour over cell time (serial and pipelined), each pick marked.

    Raises:
        ValueError: if the timeline has no cycle.
    """
    if not timeline.cycles:
        raise ValueError("the timeline has no cycle to draw")
    plt = _pyplot()
    curve = rate_curve(timeline)
    fig, ax = plt.subplots(figsize=RATE_SIZE, dpi=FIGURE_DPI)
    serial = rate_between_cycles(curve.t_cell, curve.picks)
    pipelined = rate_between_cycles(curve.t_pipelined, curve.picks)
    ax.plot(serial[:, 0], serial[:, 1], label="serial (as executed)")
    ax.plot(pipelined[:, 0], pipelined[:, 1], "--", label="executed (capture and compute beside motion)")
    picked = np.flatnonzero(np.diff(np.concatenate([[0], curve.picks])) > 0)
    ax.plot(curve.t_cell[picked], curve.serial_per_hour[picked], "o", markersize=4, label="a pick (serial)")
    ax.set_xlabel(TIME_AXIS, fontsize="small")
    ax.set_ylabel("picks per hour so far")
    ax.set_xlim(0.0, float(curve.t_cell[-1]) * 1.02 or 1.0)
    ax.set_ylim(0.0, max(1.0, float(pipelined[:, 1].max())) * 1.15)
    ax.grid(alpha=0.3)
    ax.legend(loc="lower right", fontsize="small")
    ax.set_title(_title(title, f"picks per hour on the cell timeline ({int(curve.picks[-1])} picks)"))
    return _save(fig, path, plt)


def _title(prefix: str, text: str) -> str:
    return f"{prefix}: {text}" if prefix else text


def _save(fig: Figure, path: Path, plt: ModuleType) -> Path:
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path)
    plt.close(fig)
    return path
