"""Progress of long loops (training actions, evaluation runs): a bar on a terminal, log lines elsewhere.

A tqdm bar redrawn in a log file or a CI job's output is a wall of carriage returns; there the same
figures go out as an ``INFO`` line every ``every_s`` seconds (and at the end) through the logger of the
caller's module.
"""

from __future__ import annotations

import logging
import sys
import time
from types import TracebackType
from typing import Any


class Progress:
    """Counts items towards a total and shows it: tqdm on a terminal, periodic log lines otherwise.

    Figures given to :meth:`update` are shown beside the count (``grasp=40% eps=0.30``); a figure that
    is not known yet is passed as None and shown as ``-`` rather than as ``nan``.
    """

    def __init__(
        self,
        total: int,
        *,
        desc: str,
        unit: str,
        initial: int = 0,
        enabled: bool = True,
        logger: logging.Logger | None = None,
        every_s: float = 30.0,
        terminal: bool | None = None,
    ) -> None:
        """Start counting at ``initial`` of ``total``.

        Args:
            total: items expected in all.
            desc: what is counted, shown first ("train", "eval runs").
            unit: one item's name ("action", "run").
            initial: items already done (a resumed run).
            enabled: False shows nothing at all.
            logger: where the log lines go (default: ``adqn.progress.DESC``).
            every_s: seconds between log lines when not on a terminal.
            terminal: draw a bar; None asks whether stderr is a terminal.
        """
        self.total, self.count, self.desc, self.unit = total, initial, desc, unit
        self.enabled = enabled
        self.logger = logger or logging.getLogger(f"{__name__}.{desc.replace(' ', '_')}")
        self.every_s = every_s
        self._figures: dict[str, str] = {}
        self._started = self._last_line = time.monotonic()
        self._bar: Any = None
        self._closed = False
        if enabled and (sys.stderr.isatty() if terminal is None else terminal):
            from tqdm import tqdm

            self._bar = tqdm(total=total, initial=initial, desc=desc, unit=unit)

    def update(self, n: int = 1, **figures: str | None) -> None:
        """Count ``n`` more items and show the latest ``figures`` (None: not known yet)."""
        self.count += n
        self._figures.update({k: "-" if v is None else v for k, v in figures.items()})
        if self._bar is not None:
            self._bar.set_postfix(self._figures, refresh=False)
            self._bar.update(n)
        elif self.enabled and time.monotonic() - self._last_line >= self.every_s:
            self._log()

    def close(self) -> None:
        """Finish the bar, or write the last log line."""
        if self._bar is not None:
            self._bar.close()
            self._bar = None
        elif self.enabled and not self._closed:
            self._log()
        self._closed = True

    def line(self) -> str:
        """The progress as one line: ``train 120/1500 actions (8%) grasp=40% eps=0.300``."""
        share = f" ({self.count / self.total:.0%})" if self.total else ""
        figures = "".join(f" {k}={v}" for k, v in self._figures.items())
        return f"{self.desc} {self.count}/{self.total} {self.unit}s{share}{figures}"

    def _log(self) -> None:
        self._last_line = time.monotonic()
        self.logger.info("%s", self.line())

    def __enter__(self) -> Progress:
        return self

    def __exit__(
        self, kind: type[BaseException] | None, value: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.close()
