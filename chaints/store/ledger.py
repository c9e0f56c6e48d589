"""The ledger of finished cases: compact records written by the ranks that ran them.

A case file is the full record of one case, but reopening 10^5 of them to
resume a study, report its status or build its dataset costs many minutes.
So the rank that ran a case also keeps a compact record of it: status,
reason, metrics, solver statistics, the tip height and support tension at
the frames, and the size and modification time of the case file it wrote.
Each rank flushes its records every :data:`FLUSH_RECORDS` records or
:data:`FLUSH_SECONDS` seconds to a new file ``<output>/records/*.npz``,
written atomically and never modified. A record is believed only while the
case file still has that size and mtime (:meth:`Ledger.entry`): a replaced,
recomputed or damaged file falls back to the file itself, and a record lost
with a killed rank costs one file read, never a result. Damage that keeps
size and mtime (bit rot) is the case file's checksums' to find
(:class:`chaints.store.folder.Results` verifies them behind every record it believes).
A ledger file the disk refuses is :class:`chaints._util.atomicfile.WriteError`.
"""

from __future__ import annotations

import json
import os
import socket
import time
from collections.abc import Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .._util.atomicfile import atomic_path
from ..schema.quantities import METRICS, SOLVER_STATS

FLUSH_RECORDS = 256
FLUSH_SECONDS = 60.0
FOLDER = "records"
SERIES = ("time", "tip_y", "support_tension")  # the per-frame arrays of a record


@dataclass(frozen=True)
class Entry:
    """Where one case's record is: its ledger file and row, and the case file it describes."""

    chunk: Path
    row: int
    size: int
    mtime_ns: int
    written: float


def file_identity(path: Path) -> tuple[int, int] | None:
    """(size, mtime_ns) of ``path``, or None when it does not exist."""
    try:
        st = path.stat()
    except FileNotFoundError:
        return None
    return st.st_size, st.st_mtime_ns


class LedgerWriter:
    """One process's records, flushed to new ledger files in ``folder``."""

    def __init__(self, folder: str | Path, versions: Mapping[str, str]) -> None:
        self.folder = Path(folder)
        self.versions = json.dumps(dict(versions), sort_keys=True)
        self._prefix = f"{socket.gethostname()}-{os.getpid()}-{time.time_ns()}"
        self._seq = 0
        self._rows: list[dict[str, Any]] = []
        self._last_flush = time.monotonic()

    def add(
        self,
        case_hash: str,
        case_file: Path,
        status: str,
        reason: str,
        metrics: Mapping[str, float],
        solver: Mapping[str, Any],
        series: Mapping[str, np.ndarray],
    ) -> None:
        """Record one finished case whose file ``case_file`` is written and final."""
        ident = file_identity(case_file)
        if ident is None:
            return  # nothing on disk to vouch for: the next reader opens the (absent) file
        stats = [solver.get(k) for k in SOLVER_STATS]
        self._rows.append(
            {
                "hash": case_hash,
                "status": status,
                "reason": reason,
                "metrics": [float(metrics.get(k, np.nan)) for k in METRICS],
                "stats": [float(v) if isinstance(v, (int, float)) else np.nan for v in stats],
                "size": ident[0],
                "mtime_ns": ident[1],
                "written": time.time(),
                **{k: np.asarray(series.get(k, ()), dtype=float) for k in SERIES},
            }
        )
        if len(self._rows) >= FLUSH_RECORDS or time.monotonic() - self._last_flush > FLUSH_SECONDS:
            self.flush()

    def flush(self) -> Path | None:
        """Write the records kept so far to a new ledger file; returns it (None if none)."""
        self._last_flush = time.monotonic()
        if not self._rows:
            return None
        rows, self._rows = self._rows, []
        lengths = np.array([r["time"].size for r in rows])
        arrays = {
            "hash": np.array([r["hash"] for r in rows]),
            "status": np.array([r["status"] for r in rows]),
            "reason": np.array([r["reason"] for r in rows]),
            "metric_names": np.array(list(METRICS)),
            "metrics": np.array([r["metrics"] for r in rows], dtype=float),
            "stat_names": np.array(list(SOLVER_STATS)),
            "stats": np.array([r["stats"] for r in rows], dtype=float),
            "size": np.array([r["size"] for r in rows], dtype=np.int64),
            "mtime_ns": np.array([r["mtime_ns"] for r in rows], dtype=np.int64),
            "written": np.array([r["written"] for r in rows]),
            "offsets": np.concatenate([[0], np.cumsum(lengths)]).astype(np.int64),
            "versions": np.array(self.versions),
            **{k: np.concatenate([r[k] for r in rows]) for k in SERIES},
        }
        path = self.folder / f"{self._prefix}-{self._seq:05d}.npz"
        self._seq += 1
        with atomic_path(path) as tmp, open(tmp, "wb") as fh:
            # numpy's default, named: the stub would otherwise match **arrays against it
            np.savez(fh, allow_pickle=True, **arrays)
        return path


class Ledger:
    """Every record under ``folder``, indexed by case hash (the newest record of each case)."""

    def __init__(self, folder: str | Path) -> None:
        self.folder = Path(folder)
        self.entries: dict[str, Entry] = {}
        self._small: dict[Path, dict[str, np.ndarray]] = {}
        for chunk in sorted(self.folder.glob("*.npz")):
            try:
                with np.load(chunk) as z:
                    small = {
                        k: z[k]
                        for k in (
                            "hash",
                            "status",
                            "reason",
                            "metric_names",
                            "metrics",
                            "stat_names",
                            "stats",
                            "size",
                            "mtime_ns",
                            "written",
                            "versions",
                        )
                    }
            except (OSError, ValueError, KeyError):
                continue  # not a ledger file of ours: the case files still hold everything
            self._small[chunk] = small
            for row, h in enumerate(small["hash"].tolist()):
                old = self.entries.get(h)
                if old is None or small["written"][row] > old.written:
                    self.entries[h] = Entry(
                        chunk,
                        row,
                        int(small["size"][row]),
                        int(small["mtime_ns"][row]),
                        float(small["written"][row]),
                    )

    def entry(self, case_hash: str, case_file: Path) -> Entry | None:
        """The record of ``case_hash`` if ``case_file`` is still the file it describes."""
        e = self.entries.get(case_hash)
        if e is None or file_identity(case_file) != (e.size, e.mtime_ns):
            return None
        return e

    def summary(self, e: Entry) -> dict[str, Any]:
        """Status, reason, metrics, solver statistics and versions of one record."""
        s = self._small[e.chunk]
        metrics = dict(zip(s["metric_names"].tolist(), s["metrics"][e.row].tolist(), strict=True))
        solver = dict(zip(s["stat_names"].tolist(), s["stats"][e.row].tolist(), strict=True))
        return {
            "status": str(s["status"][e.row]),
            "reason": str(s["reason"][e.row]),
            "metrics": metrics,
            "solver": solver,
            "versions": json.loads(str(s["versions"])),
        }

    def series(
        self, entries: list[Entry], fields: tuple[str, ...] = SERIES
    ) -> Iterator[tuple[Entry, dict[str, np.ndarray]]]:
        """(entry, {field: array}) for ``entries``, one ledger file in memory.

        ``fields`` are among :data:`SERIES`; only those are read.
        """
        by_chunk: dict[Path, list[Entry]] = {}
        for e in entries:
            by_chunk.setdefault(e.chunk, []).append(e)
        for chunk, group in by_chunk.items():
            with np.load(chunk) as z:
                off = z["offsets"]
                data = {k: z[k] for k in fields}
            for e in group:
                a, b = off[e.row], off[e.row + 1]
                yield e, {k: v[a:b] for k, v in data.items()}
