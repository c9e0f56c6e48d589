"""The ledger of finished cases: compact records written by the ranks that ran them.

A case file is the full record of one case, but reopening 10^5 of them to
resume a study, report its status or build its dataset costs many minutes
(and reads every byte of every file). So the rank that ran a case also keeps
a compact record of it: status, reason, metrics, solver statistics, the tip
height and support tension at the frames, the size and modification time of
the case file it wrote and the sha256 of that file's bytes (computed from its
image in memory, :class:`chaints.store.casefile.Written`). Each rank flushes
its records every :data:`FLUSH_RECORDS` records or :data:`FLUSH_SECONDS`
seconds to a new file ``<output>/records/*.npz``, written atomically and never
modified; :meth:`Ledger.compact` (``chaints merge``) replaces them by one.

A record is believed while the case file still has its size and mtime
(:meth:`Ledger.entry`), without opening the file: resume, status and the
dataset read the ledger only. A replaced, recomputed or damaged-and-rewritten
file falls back to the file itself, and a record lost with a killed rank
costs one file read, never a result. Damage that keeps size and mtime (bit
rot, a swapped file) is what the digest is for: ``chaints verify`` compares
every file with it, and a case file opened to be read is checked against it
(:func:`chaints.store.folder.damage_of`). A ledger file the disk refuses is
:class:`chaints._util.atomicfile.WriteError`.

Layout 2 (``layout = 2``) adds the digest and keeps the versions per record
(a compacted file holds records of several runs); layout 1 files are read,
their records without a digest.
"""

from __future__ import annotations

import json
import os
import socket
import time
import zipfile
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
LAYOUT = 2
#: the small arrays of a ledger file, one value per record: read for every record
_SMALL = ("hash", "status", "reason", "metrics", "stats", "size", "mtime_ns", "written")


@dataclass(frozen=True)
class Entry:
    """Where one case's record is: its ledger file and row, and the case file it describes."""

    chunk: Path
    row: int
    size: int
    mtime_ns: int
    written: float
    digest: str  # sha256 of the case file's bytes, "" when the record does not say (layout 1)


def file_identity(path: str | Path) -> tuple[int, int] | None:
    """(size, mtime_ns) of ``path``, or None when it does not exist."""
    try:
        st = os.stat(path)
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
        digest: str = "",
    ) -> None:
        """Record one finished case whose file ``case_file`` is written and final.

        ``digest`` is the sha256 of the file's bytes (:class:`chaints.store.casefile.Written`);
        empty when unknown (the file is then checked by its checksums alone).
        """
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
                "digest": digest,
                "version": self.versions,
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
        path = self.folder / f"{self._prefix}-{self._seq:05d}.npz"
        self._seq += 1
        return write_records(path, rows)


def write_records(path: Path, rows: list[dict[str, Any]]) -> Path:
    """Write ``rows`` (dicts of :data:`_SMALL`, ``digest``, ``version`` and :data:`SERIES`)
    as one ledger file of layout 2, atomically."""
    columns = {
        k: [r[k] for r in rows]
        for k in ("hash", "status", "reason", "size", "mtime_ns", "written", "digest")
    }
    return write_columns(
        path,
        {
            **columns,
            "metrics": np.array([r["metrics"] for r in rows], dtype=float),
            "stats": np.array([r["stats"] for r in rows], dtype=float),
            "versions": [r["version"] for r in rows],
            "lengths": [r["time"].size for r in rows],
            **{k: np.concatenate([r[k] for r in rows]) for k in SERIES},
        },
    )


def write_columns(path: Path, c: Mapping[str, Any]) -> Path:
    """Write records given by column (``hash`` ... ``digest`` as in :data:`_SMALL`, ``metrics``
    and ``stats`` as 2-d arrays, ``versions`` the JSON text of each, ``lengths`` of their
    series and the :data:`SERIES` concatenated) as one ledger file of layout 2, atomically."""
    n = len(c["hash"])
    versions, index = np.unique(np.array(c["versions"], dtype=str), return_inverse=True)
    arrays = {
        "layout": np.array(LAYOUT),
        "hash": np.array(c["hash"], dtype=str),
        "status": np.array(c["status"], dtype=str),
        "reason": np.array(c["reason"], dtype=str),
        "metric_names": np.array(list(METRICS)),
        "metrics": np.asarray(c["metrics"], dtype=float).reshape(n, len(METRICS)),
        "stat_names": np.array(list(SOLVER_STATS)),
        "stats": np.asarray(c["stats"], dtype=float).reshape(n, len(SOLVER_STATS)),
        "size": np.array(c["size"], dtype=np.int64),
        "mtime_ns": np.array(c["mtime_ns"], dtype=np.int64),
        "written": np.array(c["written"], dtype=float),
        # ASCII bytes: a quarter of the unicode array, which every reader of the ledger loads
        "digest": np.array([d.encode() for d in c["digest"]], dtype="S64"),
        "version_table": versions,
        "version_index": index.astype(np.int32).reshape(n),
        "offsets": np.concatenate([[0], np.cumsum(c["lengths"])]).astype(np.int64),
        **{k: np.asarray(c[k], dtype=float) for k in SERIES},
    }
    with atomic_path(path) as tmp, open(tmp, "wb") as fh:
        # numpy's default, named: the stub would otherwise match **arrays against it
        np.savez(fh, allow_pickle=True, **arrays)
    return path


class Ledger:
    """Every record under ``folder``, indexed by case hash (the newest record of each case).

    A case hash of 16 hex digits also finds a record written under its first 12 (the case
    names of chaints 0.2.0 and before, :func:`chaints.store.folder.adopt_short_hashes`).
    """

    def __init__(self, folder: str | Path) -> None:
        self.folder = Path(folder)
        self.entries: dict[str, Entry] = {}
        self._small: dict[Path, dict[str, np.ndarray]] = {}
        for chunk in sorted(self.folder.glob("*.npz")):
            try:
                small = _read_small(chunk)
            except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile):
                continue  # not a ledger file of ours: the case files still hold everything
            self._small[chunk] = small
            columns = zip(
                *(small[k].tolist() for k in ("hash", "written", "size", "mtime_ns")),
                small["digest"].astype(str).tolist(),  # bytes decoded as one array
                strict=True,
            )
            for row, (h, written, size, mtime_ns, digest) in enumerate(columns):
                old = self.entries.get(h)
                if old is None or written > old.written:
                    self.entries[h] = Entry(chunk, row, size, mtime_ns, written, digest)

    @property
    def chunks(self) -> list[Path]:
        """The ledger files read."""
        return list(self._small)

    def entry(self, case_hash: str, case_file: str | Path) -> Entry | None:
        """The record of ``case_hash`` if ``case_file`` is still the file it describes."""
        e = self.entries.get(case_hash)
        if e is None and len(case_hash) > SHORT_HASH:
            e = self.entries.get(case_hash[:SHORT_HASH])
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
            "versions": json.loads(str(s["version_table"][s["version_index"][e.row]])),
        }

    def gather(self, entries: list[Entry]) -> dict[str, np.ndarray]:
        """The records of ``entries`` as arrays, in their order: ``status``, ``reason``,
        ``metrics`` (records x :data:`~chaints.schema.quantities.METRICS`), ``stats``
        (x :data:`~chaints.schema.quantities.SOLVER_STATS`) and ``versions`` (the JSON
        text of each record's versions); gathered a ledger file at a time.
        """
        n = len(entries)
        out = {
            "status": np.empty(n, dtype=object),
            "reason": np.empty(n, dtype=object),
            "metrics": np.full((n, len(METRICS)), np.nan),
            "stats": np.full((n, len(SOLVER_STATS)), np.nan),
            "versions": np.empty(n, dtype=object),
        }
        by_chunk: dict[Path, list[int]] = {}
        for i, e in enumerate(entries):
            by_chunk.setdefault(e.chunk, []).append(i)
        for chunk, which in by_chunk.items():
            s = self._small[chunk]
            rows = np.array([entries[i].row for i in which], dtype=np.int64)
            for k in ("status", "reason", "metrics", "stats"):
                out[k][which] = s[k][rows]
            out["versions"][which] = s["version_table"][s["version_index"][rows]]
        return out

    def gather_series(
        self, entries: list[Entry], fields: tuple[str, ...] = SERIES
    ) -> Iterator[tuple[np.ndarray, np.ndarray, dict[str, np.ndarray]]]:
        """The series of ``entries`` a ledger file at a time, concatenated: for each file,
        (which of ``entries``, by position in the list; their lengths; {field: values}).

        Each ledger file is read once, its records' values picked by one index array.
        """
        by_chunk: dict[Path, list[int]] = {}
        for i, e in enumerate(entries):
            by_chunk.setdefault(e.chunk, []).append(i)
        for chunk, which in by_chunk.items():
            rows = np.array([entries[i].row for i in which], dtype=np.int64)
            with np.load(chunk) as z:
                off = z["offsets"]
                data = {k: z[k] for k in fields}
            start, lengths = off[rows], off[rows + 1] - off[rows]
            # the values of record r are off[r] .. off[r + 1]: one index array for them all
            first = np.cumsum(lengths) - lengths
            idx = np.repeat(start - first, lengths) + np.arange(int(lengths.sum()))
            yield np.array(which), lengths, {k: v[idx] for k, v in data.items()}

    def compact(self, keep: Mapping[str, Entry]) -> list[Path]:
        """Replace the ledger files read by files holding the records ``keep`` (key: the case
        hash to file them under), in its order; returns them (none when nothing changes).

        A file holds at most :data:`COMPACT_FRAMES` frames of series (so that a reader
        holds a bounded amount in memory). The new files are written before any old one is
        removed, and only the files this ledger read are removed: a record a running sweep
        flushes meanwhile stays.
        """
        items = list(keep.items())
        if len(self._small) == 1:  # compact already, unless records are dropped or renamed
            (only,) = self._small.values()
            rows = [e.row for _, e in items]
            if only["hash"].tolist() == [h for h, _ in items] and rows == sorted(rows):
                return []
        written = []
        stamp = f"{socket.gethostname()}-{os.getpid()}-{time.time_ns()}"
        for part, group in enumerate(_parts(items, self._lengths(items))):
            hashes, entries = [h for h, _ in group], [e for _, e in group]
            got = self.gather(entries)
            lengths = np.zeros(len(entries), dtype=np.int64)
            series: dict[str, list[tuple[np.ndarray, np.ndarray, np.ndarray]]] = {
                k: [] for k in SERIES
            }
            for which, n, data in self.gather_series(entries):
                lengths[which] = n
                for k in SERIES:
                    series[k].append((which, n, data[k]))
            columns = {
                "hash": hashes,
                "status": got["status"].tolist(),
                "reason": got["reason"].tolist(),
                "metrics": got["metrics"],
                "stats": got["stats"],
                "size": [e.size for e in entries],
                "mtime_ns": [e.mtime_ns for e in entries],
                "written": [e.written for e in entries],
                "digest": [e.digest for e in entries],
                "versions": got["versions"].tolist(),
                "lengths": lengths,
                **{k: _in_order(series[k], lengths) for k in SERIES},
            }
            path = self.folder / f"compacted-{stamp}-{part:05d}.npz"
            written.append(write_columns(path, columns))
        for chunk in self._small:
            try:
                chunk.unlink()
            except FileNotFoundError:
                pass  # another merge compacted it first
        return written

    def _lengths(self, items: list[tuple[str, Entry]]) -> list[int]:
        """The frames of each record's series."""
        out = []
        for _, e in items:
            off = self._offsets(e.chunk)
            out.append(int(off[e.row + 1] - off[e.row]))
        return out

    def _offsets(self, chunk: Path) -> np.ndarray:
        s = self._small[chunk]
        if "offsets" not in s:
            with np.load(chunk) as z:
                s["offsets"] = z["offsets"]
        return s["offsets"]


#: frames of series in one compacted ledger file (48 MB of the three series)
COMPACT_FRAMES = 2**21


def _parts(items: list[tuple[str, Entry]], lengths: list[int]) -> Iterator[list[tuple[str, Entry]]]:
    """``items`` cut into runs of at most :data:`COMPACT_FRAMES` frames (at least one record)."""
    start, total = 0, 0
    for i, n in enumerate(lengths):
        if i > start and total + n > COMPACT_FRAMES:
            yield items[start:i]
            start, total = i, 0
        total += n
    if start < len(items):
        yield items[start:]


def _in_order(
    pieces: list[tuple[np.ndarray, np.ndarray, np.ndarray]], lengths: np.ndarray
) -> np.ndarray:
    """The series of the records concatenated in record order, from the pieces that
    :meth:`Ledger.gather_series` gives a ledger file at a time (records ``which``)."""
    first = np.concatenate([[0], np.cumsum(lengths)[:-1]]).astype(np.int64)
    out = np.empty(int(lengths.sum()))
    for which, n, values in pieces:
        starts = np.repeat(first[which] - (np.cumsum(n) - n), n)
        out[starts + np.arange(int(n.sum()))] = values
    return out


SHORT_HASH = 12  # hex digits of the case hashes of chaints 0.2.0 and before


def _row(item: tuple[str, Entry]) -> tuple[str, int]:
    return str(item[1].chunk), item[1].row


def _read_small(chunk: Path) -> dict[str, np.ndarray]:
    """The per-record arrays of one ledger file, as layout 2 has them."""
    with np.load(chunk) as z:
        small = {k: z[k] for k in (*_SMALL, "metric_names", "stat_names")}
        n = small["hash"].size
        if "layout" in z.files:
            for k in ("digest", "version_table", "version_index"):
                small[k] = z[k]
        else:  # layout 1: no digests, one versions string for the file
            small["digest"] = np.full(n, b"", dtype="S64")
            small["version_table"] = np.array([str(z["versions"])])
            small["version_index"] = np.zeros(n, dtype=np.int32)
    if small["metrics"].shape[1:] != (len(METRICS),) or small["metric_names"].tolist() != list(
        METRICS
    ):
        small["metrics"] = _by_names(small["metrics"], small["metric_names"], list(METRICS), n)
        small["metric_names"] = np.array(list(METRICS))
    if small["stat_names"].tolist() != list(SOLVER_STATS):
        small["stats"] = _by_names(small["stats"], small["stat_names"], list(SOLVER_STATS), n)
        small["stat_names"] = np.array(list(SOLVER_STATS))
    return small


def _by_names(values: np.ndarray, names: np.ndarray, want: list[str], n: int) -> np.ndarray:
    """The columns ``want`` of ``values`` (columns ``names``); NaN for a name it lacks."""
    out = np.full((n, len(want)), np.nan)
    have = {name: i for i, name in enumerate(names.tolist())}
    for j, name in enumerate(want):
        if name in have and values.size:
            out[:, j] = values[:, have[name]]
    return out
