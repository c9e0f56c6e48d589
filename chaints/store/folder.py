"""A study's output folder: where each case's file goes, which cases are done, what they gave.

Layout of ``<output>/``:

* ``cases/<h>/case-<hash>.h5``: one file per case, ``<h>`` the first two hex
  digits of its hash (256 subfolders: a 10^6-case study has about 4,000
  files a folder);
* ``records/*.npz``: the ledger (:mod:`chaints.store.ledger`);
* ``study.json``: the study's definition and text, for ``chaints merge``
  and ``chaints status``;
* ``<study>.nc``: the dataset.

A case is done when its file is complete and stores exactly this case's
resolved parameters; failed cases are done too (their reason is in the
file). :class:`Results` answers that from the ledger, without opening the
case file, while the record describes the file on disk (its size and mtime);
it opens the case file only where there is no such record, and then verifies
its checksums (:func:`chaints.store.casefile.damage`): a damaged file is not
done, one line says so and a sweep recomputes it. Damage the ledger cannot
see (bit rot that keeps size and mtime) is found by the records' digests:
``chaints verify`` (:func:`scrub`) and every case file opened to be read
(:func:`damage_of`). :func:`check_output` tells before any work whether the
folder can take the study (:func:`estimate_bytes`). Nothing here runs a case.
"""

from __future__ import annotations

import json
import os
import shutil
import sys
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from .._util.atomicfile import atomic_path, probe
from .._util.paths import check_path_names, existing_ancestor
from ..errors import InputError
from ..schema.study import Study, StudyCase, case_json, from_definition, load_study
from . import casefile
from .ledger import FOLDER, SHORT_HASH, Entry, Ledger

STALE_AGE = 120.0  # seconds: a temporary case file untouched this long is a dead writer's
STUDY_FILE = "study.json"
CASE_OVERHEAD = 96 * 1024  # bytes a case file holds besides its arrays (scalars, attributes)
RECORD_OVERHEAD = 2 * 1024  # bytes of a ledger record besides its series


def check_output(folder: str | Path, need_bytes: int = 0) -> None:
    """Raise :class:`InputError` (one line) unless ``folder`` can take ``need_bytes`` more.

    The path must be one the file system takes (:func:`chaints._util.paths.check_path_names`),
    and the folder, or the nearest existing parent it would be created in (nothing
    is created), must take a small file: one is written and removed, since
    permissions do not stop root and a read-only mount shows only when written
    to; and it must have ``need_bytes`` free (``shutil.disk_usage``).
    """
    folder = check_path_names(folder)  # a name too long, a file in the way
    where = folder if folder.is_dir() else existing_ancestor(folder)
    err = probe(where, size=4096)
    if err is not None:
        inside = "" if where == folder else f" (in {where})"
        raise InputError(
            f"output folder {folder}: cannot write there{inside}: {os.strerror(err.errno or 0)}"
        )
    free = shutil.disk_usage(where).free
    if need_bytes > free:
        raise InputError(
            f"output folder {folder}: {_size(free)} free, the study needs about {_size(need_bytes)}"
        )


def estimate_bytes(study: Study, cases: Iterable[StudyCase] | None = None) -> int:
    """Bytes that running ``cases`` (default: all) and building the dataset write, at most.

    From each case's frame count (``t_end`` and ``fps``; a run stopped early
    writes fewer) and ``n_elements``: the case file's arrays uncompressed (gzip
    gains little on trajectories) and its ledger record, plus the dataset.
    """
    total = 0
    for sc in study.cases if cases is None else cases:
        frames = len(sc.case.frame_times())
        ne = sc.case.n_elements
        # nodes: position, velocity; elements: tension; t, tip (3 x 2), support (2), 5 energies,
        # wave front
        per_frame = 8 * (2 * 2 * (ne + 1) + ne + 1 + 6 + 2 + 5 + 1)
        total += frames * per_frame + CASE_OVERHEAD + 3 * 8 * frames + RECORD_OVERHEAD
    grids = {(sc.case.fps, sc.case.t_end): sc.case for sc in study.cases}
    times = sum(len(c.frame_times()) for c in grids.values())  # >= the dataset's t
    total += len(study.cases) * (2 * 8 * times + 1024) + CASE_OVERHEAD
    return total


def _size(n: float) -> str:
    for unit in ("bytes", "KiB", "MiB", "GiB", "TiB"):
        if n < 1024 or unit == "TiB":
            return f"{n:.0f} {unit}" if unit == "bytes" else f"{n:.1f} {unit}"
        n /= 1024
    return f"{n} bytes"


def case_path(study: Study, sc: StudyCase) -> Path:
    """Where the case file of ``sc`` lives."""
    return study.output / case_relpath(sc)


def case_relpath(sc: StudyCase) -> str:
    """:func:`case_path` relative to the output folder, ``cases/<h>/case-<hash>.h5``."""
    return f"cases/{sc.hash[:2]}/{sc.filename}"


def case_files(output: str | Path) -> list[Path]:
    """Every case file under ``output``."""
    return sorted(Path(output).glob("cases/*/case-*.h5"))


def adopt_flat_layout(output: str | Path) -> int:
    """Move case files of the flat layout of chaints 0.1.0 into ``cases/<h>/``; how many."""
    moved = 0
    for p in Path(output).glob("case-*.h5"):
        dest = Path(output) / "cases" / p.name[5:7] / p.name
        dest.parent.mkdir(parents=True, exist_ok=True)
        p.replace(dest)
        moved += 1
    return moved


def adopt_short_hashes(study: Study) -> int:
    """Rename the case files of ``study`` named by 12-digit hashes (chaints 0.2.0 and before)
    to their names now (16 digits); how many.

    A rename keeps size and mtime, so the ledger's records of them, filed under the short
    hashes, still describe them (:meth:`chaints.store.ledger.Ledger.entry`). A file whose
    name matches no case of the study is left where it is.
    """
    cases = study.output / "cases"
    if not cases.is_dir():
        return 0
    short = {sc.hash[:SHORT_HASH]: sc for sc in study.cases}
    moved = 0
    for p in cases.glob("*/case-" + "?" * SHORT_HASH + ".h5"):
        sc = short.get(p.name[5 : 5 + SHORT_HASH])
        dest = None if sc is None else case_path(study, sc)
        if dest is not None and not dest.exists():
            p.rename(dest)
            moved += 1
    return moved


def case_attrs(study: Study, sc: StudyCase) -> dict[str, Any]:
    """Root attributes a case file carries so that ``chaints merge`` needs nothing else
    (the PETSc options it ran with are :func:`chaints.solver.run.provenance`'s)."""
    return {
        "case_hash": sc.hash,
        "case_json": case_json(sc.case),
        "study_name": study.name,
        "study": study.text,
        "study_definition": study.definition_json(),
        "sweep_index": list(sc.sweep_index),
        "sweep_coords": json.dumps(sc.coords),
    }


def write_study_file(study: Study) -> Path:
    """``<output>/study.json``: the definition and text of the study run into this folder."""
    path = study.output / STUDY_FILE
    with atomic_path(path) as tmp:
        tmp.write_text(json.dumps({"definition": study.definition(), "text": study.text}))
    return path


def read_study(output: str | Path, study_file: str | Path | None = None) -> Study:
    """The study of an output folder: ``study_file`` if given, else the one stored there.

    Stored means ``study.json``, or else the newest complete case file's
    ``study_definition`` (folders of older runs).

    Parameters
    ----------
    output
        A study's output folder.
    study_file
        A study file to read instead, with ``output`` as its output folder.

    Returns
    -------
    chaints.schema.study.Study
        The study, its cases expanded as when it ran.

    Raises
    ------
    chaints.errors.InputError
        ``output`` is no folder, its ``study.json`` is not a study record, or it holds
        neither that nor a complete case file of a sweep.
    """
    output = Path(output)
    if not output.is_dir():
        raise InputError(f"{output}: no such folder")
    if study_file is not None:
        return load_study(study_file, output=output)
    stored = output / STUDY_FILE
    if stored.exists():
        try:
            data = json.loads(stored.read_text())
            return from_definition(
                data["definition"], output=output, text=data["text"], source=str(stored)
            )
        except (ValueError, KeyError, TypeError) as err:
            raise InputError(f"{stored}: not a chaints study record ({err})") from None
    newest = None
    for p in [*case_files(output), *output.glob("case-*.h5")]:  # (the second: 0.1.0 folders)
        s = casefile.complete_summary(p)
        if s is not None and "study_definition" in s["attrs"]:
            mtime = p.stat().st_mtime
            if newest is None or mtime > newest[0]:
                newest = (mtime, s["attrs"])
    if newest is None:
        raise InputError(f"{output}: no {STUDY_FILE} and no complete case file of a chaints sweep")
    attrs = newest[1]
    return from_definition(
        json.loads(attrs["study_definition"]),
        output=output,
        text=attrs.get("study", ""),
        source=str(output),
    )


class Results:
    """What a study's output folder holds for each case: from the ledger, else the case file.

    A ledger record that describes the case file on disk is believed without opening
    the file. A case without one is read from its file; with ``verify`` (the default)
    that file must also pass :func:`chaints.store.casefile.damage`, else one line goes
    to ``warn`` (``chaints: <file> is damaged (checksum): recomputing``, the last word
    ``damaged_action``) and its reason to :attr:`damaged` (by case index). Each case is
    looked up once: later calls give the first answer. :attr:`opened` counts the case
    files opened. A folder of chaints 0.2.0 or before has its case files renamed to the
    16-digit hashes first (:func:`adopt_short_hashes`, :attr:`adopted` of them).
    """

    def __init__(
        self,
        study: Study,
        *,
        verify: bool = True,
        damaged_action: str = "recomputing",
        warn: Callable[[str], None] | None = None,
    ) -> None:
        self.study = study
        self._root = str(study.output)
        self.ledger = Ledger(study.output / FOLDER)
        if not self.ledger.entries or any(len(h) == SHORT_HASH for h in self.ledger.entries):
            self.adopted = adopt_short_hashes(study)  # a folder of chaints 0.2.0 or before
        else:
            self.adopted = 0
        self.verify = verify
        self.damaged_action = damaged_action
        self.warn = warn or _print_err
        self.damaged: dict[int, str] = {}
        self.opened = 0
        self._found: dict[int, Entry | dict[str, Any] | None] = {}

    def entry(self, sc: StudyCase) -> Entry | None:
        """The ledger's record of ``sc`` when it still describes the case file on disk."""
        # a string, not a Path: at 10^5 cases pathlib's joins cost more than the stat
        return self.ledger.entry(sc.hash, f"{self._root}/{case_relpath(sc)}")

    def locate(self, sc: StudyCase) -> Entry | dict[str, Any] | None:
        """Where ``sc``'s result is: its ledger record (believed), the summary read from its
        verified case file (status, reason, metrics, solver statistics, versions), or None
        when it is not done (its file damaged included). Without building a summary from a
        record: the dataset gathers those a ledger file at a time.
        """
        if sc.index not in self._found:
            self._found[sc.index] = self._locate(sc)
        return self._found[sc.index]

    def lookup(self, sc: StudyCase) -> tuple[Entry | None, dict[str, Any] | None]:
        """(ledger entry or None, summary or None): where ``sc``'s result is, and what it says.

        The summary has status, reason, metrics, solver statistics and versions;
        None when the case is not done (its file damaged included).
        """
        found = self.locate(sc)
        if isinstance(found, Entry):
            return found, self.ledger.summary(found)
        return None, found

    def _locate(self, sc: StudyCase) -> Entry | dict[str, Any] | None:
        e = self.entry(sc)
        if e is not None:
            return e
        path = case_path(self.study, sc)
        if not path.exists():
            return None
        self.opened += 1
        summary = self._file_summary(sc)
        if summary is not None and not self.verify:
            return summary
        reason = casefile.damage(path)
        if reason is None:
            return summary
        self.damaged[sc.index] = reason
        self.warn(f"chaints: {path} is damaged ({reason}): {self.damaged_action}")
        return None

    def summary(self, sc: StudyCase) -> dict[str, Any] | None:
        """What :meth:`lookup` says of ``sc`` (None when it is not done)."""
        return self.lookup(sc)[1]

    def _file_summary(self, sc: StudyCase) -> dict[str, Any] | None:
        s = casefile.complete_summary(case_path(self.study, sc))
        if s is None or s["attrs"].get("case_json") != case_json(sc.case):
            return None
        return {**s, "versions": s["attrs"]}

    def done(self, sc: StudyCase) -> bool:
        """True when ``sc`` has a complete case file of exactly this case (ok or failed),
        believed from its ledger record or read and verified."""
        return self.locate(sc) is not None  # (no summary built: a resume asks this 10^5 times)

    def compact(self) -> list[Path]:
        """Compact the ledger (:meth:`chaints.store.ledger.Ledger.compact`): the newest record
        of every case, filed under its hash now; a record of a file that was replaced since
        is dropped, and records of cases of no case of this study are kept as they are."""
        keep: dict[str, Entry] = {}
        claimed: set[str] = set()
        for sc in self.study.cases:
            e = self.entry(sc)
            if e is not None:
                keep[sc.hash] = e
            claimed.update((sc.hash, sc.hash[:SHORT_HASH]))
        for h, e in self.ledger.entries.items():
            if h not in claimed:
                keep[h] = e
        return self.ledger.compact(keep)


@dataclass
class Scrubbed:
    """What :func:`scrub` found in the case files of some cases of a study."""

    checked: int = 0  # case files read
    by_digest: int = 0  # of them, checked against their ledger record's sha256
    bytes_read: int = 0
    damaged: dict[int, str] = field(default_factory=dict)  # case index -> reason


def scrub(study: Study, cases: Iterable[StudyCase], ledger: Ledger | None = None) -> Scrubbed:
    """Read the case files of ``cases`` in full and say which are damaged.

    A file with a ledger record that describes it is compared with the record's sha256
    (and its arrays' checksums); one without is checked by its checksums alone
    (:func:`chaints.store.casefile.damage`). Cases without a file are not counted.

    Parameters
    ----------
    study
        The study, with its output folder.
    cases
        The cases to check (one rank's share of them, for ``chaints verify`` on MPI).
    ledger
        The folder's ledger, if already read.

    Returns
    -------
    Scrubbed
        The counts, and the damaged cases with their reasons.
    """
    ledger = Ledger(study.output / FOLDER) if ledger is None else ledger
    out = Scrubbed()
    for sc in cases:
        path = case_path(study, sc)
        try:
            size = path.stat().st_size
        except FileNotFoundError:
            continue
        e = ledger.entry(sc.hash, path)
        digest = None if e is None or not e.digest else e.digest
        out.checked += 1
        out.by_digest += digest is not None
        out.bytes_read += size
        reason = casefile.damage(path, digest)
        if reason is not None:
            out.damaged[sc.index] = reason
    return out


def damage_of(path: str | Path) -> str | None:
    """Why the case file at ``path`` cannot be trusted (:func:`chaints.store.casefile.damage`),
    against the digest of its ledger record when it lies in a study's output folder.

    For readers that open a case file (``open_case``, ``chaints plot``): the checksums of
    its arrays, and the sha256 of its bytes, which also covers its metrics and attributes.

    Parameters
    ----------
    path
        A case file, in ``<output>/cases/<h>/`` or anywhere.

    Returns
    -------
    str or None
        The reason (``"digest"``, ``"checksum"``, ...), None when it is intact.
    """
    path = Path(path)
    digest = None
    output = _output_of(path)
    if output is not None and (output / FOLDER).is_dir():
        e = Ledger(output / FOLDER).entry(path.name[5:-3], path)
        digest = None if e is None else e.digest
    return casefile.damage(path, digest)


def check_intact(path: str | Path) -> None:
    """Raise :class:`InputError` (one line) when the case file at ``path`` is damaged
    (:func:`damage_of`); a missing or incomplete file is left to the reader to report.

    Parameters
    ----------
    path
        A case file about to be read.

    Raises
    ------
    chaints.errors.InputError
        The file is damaged: the line names the reason and how to recompute it.
    """
    path = Path(path)
    if not path.exists():
        return
    reason = damage_of(path)
    if reason is None or reason == "incomplete":
        return
    output = _output_of(path)
    fix = (
        "run the case again"
        if output is None
        else f"chaints verify {output} --recompute recomputes it"
    )
    raise InputError(f"{path}: the case file is damaged ({reason}): {fix}")


def _output_of(path: Path) -> Path | None:
    """The output folder of a case file at ``<output>/cases/<h>/case-<hash>.h5``, else None."""
    name = path.name
    if path.parent.parent.name == "cases" and name.startswith("case-") and name.endswith(".h5"):
        return path.parent.parent.parent
    return None


def _print_err(line: str) -> None:
    print(line, file=sys.stderr, flush=True)


def clean_stale(study: Study, cases: list[StudyCase]) -> None:
    """Remove temporary files a killed run left for these cases (never another slice's).

    Only files untouched for :data:`STALE_AGE`: a live writer (another sweep
    on the same folder) finishes a file in well under that.
    """
    now = time.time()
    folders: dict[Path, set[str]] = {}
    for sc in cases:
        folders.setdefault(case_path(study, sc).parent, set()).add(sc.filename)
    for folder, names in folders.items():
        for tmp in folder.glob(".case-*.tmp"):
            try:
                if (
                    tmp.name[1:].split(".h5.")[0] + ".h5" in names
                    and now - tmp.stat().st_mtime > STALE_AGE
                ):
                    tmp.unlink()
            except FileNotFoundError:
                pass
