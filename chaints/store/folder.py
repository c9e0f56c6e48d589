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
file). :class:`Results` answers that from the ledger where it can, and opens
the case file where it must; either way it verifies the case file's
checksums (:func:`chaints.store.casefile.damage`, milliseconds for NE = 100), and
a damaged file is not done: one line says so and a sweep recomputes it.
:func:`check_output` tells before any work whether the folder can take the
study (:func:`estimate_bytes`). Nothing here runs a case.
"""

from __future__ import annotations

import json
import os
import shutil
import sys
import time
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any

from .._util.atomicfile import atomic_path, probe
from .._util.paths import check_path_names, existing_ancestor
from ..errors import InputError
from ..schema.study import Study, StudyCase, case_json, from_definition, load_study
from . import casefile
from .ledger import FOLDER, Entry, Ledger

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
    return study.output / "cases" / sc.hash[:2] / sc.filename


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

    With ``verify`` (the default) a case is done only when its case file also
    passes :func:`chaints.store.casefile.damage`; a damaged one gets one line on
    ``warn`` (``chaints: <file> is damaged (checksum): recomputing``, the last
    word ``damaged_action``) and its reason in :attr:`damaged` (by case index).
    Each case is looked up once: later calls give the first answer.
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
        self.ledger = Ledger(study.output / FOLDER)
        self.verify = verify
        self.damaged_action = damaged_action
        self.warn = warn or _print_err
        self.damaged: dict[int, str] = {}
        self._found: dict[int, tuple[Entry | None, dict[str, Any] | None]] = {}

    def entry(self, sc: StudyCase) -> Entry | None:
        """The ledger's record of ``sc`` when it still describes the case file on disk."""
        return self.ledger.entry(sc.hash, case_path(self.study, sc))

    def lookup(self, sc: StudyCase) -> tuple[Entry | None, dict[str, Any] | None]:
        """(ledger entry or None, summary or None): where ``sc``'s result is, and what it says.

        The summary has status, reason, metrics, solver statistics and versions;
        None when the case is not done (its file damaged included).
        """
        if sc.index not in self._found:
            self._found[sc.index] = self._lookup(sc)
        return self._found[sc.index]

    def _lookup(self, sc: StudyCase) -> tuple[Entry | None, dict[str, Any] | None]:
        path = case_path(self.study, sc)
        e = self.entry(sc)
        found = (e, self.ledger.summary(e)) if e is not None else (None, self._file_summary(sc))
        if found[1] is None and not path.exists():
            return None, None
        if found[1] is not None and not self.verify:
            return found
        reason = casefile.damage(path)
        if reason is None:
            return found
        self.damaged[sc.index] = reason
        self.warn(f"chaints: {path} is damaged ({reason}): {self.damaged_action}")
        return None, None

    def summary(self, sc: StudyCase) -> dict[str, Any] | None:
        """What :meth:`lookup` says of ``sc`` (None when it is not done)."""
        return self.lookup(sc)[1]

    def _file_summary(self, sc: StudyCase) -> dict[str, Any] | None:
        s = casefile.complete_summary(case_path(self.study, sc))
        if s is None or s["attrs"].get("case_json") != case_json(sc.case):
            return None
        return {**s, "versions": s["attrs"]}

    def done(self, sc: StudyCase) -> bool:
        """True when ``sc`` has a complete, intact case file of exactly this case (ok or failed)."""
        return self.summary(sc) is not None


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
