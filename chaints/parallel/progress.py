"""What rank 0 tells the user during and after a sweep: progress, ETA, the table of cases.

The log lines go to this module's logger (INFO); ``chaints sweep`` shows them on stderr.
"""

from __future__ import annotations

import logging
import math
import sys
import threading
import time
from typing import Any, TextIO

from tqdm import tqdm

from ..schema.study import Study, StudyCase

log = logging.getLogger(__name__)


def _hms(seconds: float) -> str:
    if not math.isfinite(seconds):
        return "?"
    s = int(round(seconds))
    return (
        f"{s // 3600}:{s // 60 % 60:02d}:{s % 60:02d}" if s >= 3600 else f"{s // 60}:{s % 60:02d}"
    )


LOG_INTERVAL = 1.0  # seconds between log lines of cases that went well


class Progress:
    """Done/total, failed, elapsed and ETA; a tqdm bar on a terminal, log lines otherwise.

    The ETA weighs the cases by their estimated cost (the longest run first).
    In log mode every case that is not ok gets a line, the others one line per
    :data:`LOG_INTERVAL` at most (a batch log of 10^5 fast cases stays
    readable). Thread-safe: the coordinator thread and rank 0's own worker
    both report.

    Parameters
    ----------
    study
        The study (its name labels the bar).
    todo
        The cases to run, with their estimated costs.
    mode
        ``"bar"`` (tqdm on ``stream``), ``"log"`` (lines through this module's
        logger, INFO), ``"none"``, or ``"auto"``: a bar when ``stream`` is a
        terminal, else log lines.
    stream
        The bar's stream (default ``sys.stderr``).
    """

    def __init__(
        self, study: Study, todo: list[StudyCase], mode: str = "auto", stream: TextIO | None = None
    ) -> None:
        self.stream = stream or sys.stderr
        if mode == "auto":
            mode = "bar" if getattr(self.stream, "isatty", lambda: False)() else "log"
        self.enabled = mode != "none"
        self.cost = {sc.index: sc.cost for sc in todo}
        self.label = {sc.index: sc.label() for sc in todo}
        self.total = len(todo)
        self.total_cost = sum(self.cost.values()) or 1.0
        self.done = self.failed = 0
        self.done_cost = 0.0
        self.t0 = self.last_line = time.perf_counter()
        self.lock = threading.Lock()
        self.bar = None
        if mode == "bar" and self.total:
            self.bar = tqdm(
                total=self.total, desc=study.name, unit="case", file=self.stream, dynamic_ncols=True
            )

    def eta(self) -> float:
        """Seconds left, from the cost done so far (NaN before the first case)."""
        if self.done_cost <= 0:
            return math.nan
        el = time.perf_counter() - self.t0
        return el * (self.total_cost - self.done_cost) / self.done_cost

    def update(self, rec: dict[str, Any]) -> None:
        """One case ended: ``rec`` is its record (``index``, ``status``, ``reason``,
        ``wall``, ``rank``)."""
        with self.lock:
            self.done += 1
            self.failed += rec["status"] == "failed"
            self.done_cost += self.cost.get(rec["index"], 0.0)
            if not self.enabled:
                return
            label = self.label.get(rec["index"], "")
            if self.bar is not None:
                self.bar.set_postfix(failed=self.failed, eta=_hms(self.eta()), refresh=False)
                self.bar.update(1)
                if rec["status"] != "ok":
                    self.bar.write(f"  {rec['status']}: {label}: {rec['reason']}")
                return
            now = time.perf_counter()
            quiet = rec["status"] == "ok" and self.done < self.total
            if quiet and self.done > 10 and now - self.last_line < LOG_INTERVAL:
                return
            self.last_line = now
            el = now - self.t0
            line = (
                f"[{self.done}/{self.total}] failed {self.failed}, elapsed {_hms(el)}, "
                f"ETA {_hms(self.eta())} | {label}: "
                f"{rec['status']} in {rec['wall']:.1f} s on rank {rec['rank']}"
            )
            if rec["status"] != "ok":
                line += f" ({rec['reason']})"
            log.info("%s", line)

    def close(self) -> None:
        """End the bar (log mode: nothing to do)."""
        if self.bar is not None:
            self.bar.close()


def format_table(rows: list[dict], limit: int = 60) -> str:
    """The end-of-sweep table: one line a case (only those not ok beyond ``limit`` rows).

    Parameters
    ----------
    rows
        The rows of :attr:`chaints.parallel.sweep.SweepResult.rows`.
    limit
        The most rows shown in full.

    Returns
    -------
    str
        The table, its lines joined by newlines (no newline at the end).
    """
    shown = rows if len(rows) <= limit else [r for r in rows if r["status"] != "ok"]
    w = max([len("case")] + [len(r["case"]) for r in shown])
    out = [f"{'case':<{w}}  {'status':<7} {'fall_ratio':>10} {'wall s':>7} {'run':>7}  reason"]
    for r in shown:
        fr = r["fall_ratio"]
        fr = "nan" if fr is None or not math.isfinite(fr) else f"{fr:.5f}"
        run = "skipped" if r["skipped"] else f"rank {r['rank']}"
        wall = r["wall"]
        wall = "-" if not math.isfinite(wall) else f"{wall:.1f}"
        out.append(f"{r['case']:<{w}}  {r['status']:<7} {fr:>10} {wall:>7} {run:>7}  {r['reason']}")
    if len(rows) > limit:
        out.append(f"({len(rows) - len(shown)} ok cases not shown)")
    return "\n".join(out)
