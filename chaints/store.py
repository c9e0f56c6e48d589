"""A study's output folder: where each case's file goes, which cases are done, what they gave.

Layout of ``<output>/``:

* ``cases/<h>/case-<hash>.h5``: one file per case, ``<h>`` the first two hex
  digits of its hash (256 subfolders: a 10^6-case study has about 4,000
  files a folder);
* ``records/*.npz``: the ledger (:mod:`chaints.ledger`);
* ``study.json``: the study's definition and text, for ``chaints merge``
  and ``chaints status``;
* ``<study>.nc``: the dataset.

A case is done when its file is complete and stores exactly this case's
resolved parameters; failed cases are done too (their reason is in the
file). :class:`Results` answers that from the ledger where it can and opens
the case file only where it must. Nothing here runs a case.
"""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Any

from . import casefile
from .atomicfile import atomic_path
from .errors import InputError
from .ledger import FOLDER, Entry, Ledger
from .study import Study, StudyCase, case_json, from_definition, load_study

STALE_AGE = 120.0  # seconds: a temporary case file untouched this long is a dead writer's
STUDY_FILE = "study.json"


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


def case_attrs(study: Study, sc: StudyCase, petsc_args: list[str]) -> dict[str, Any]:
    """Root attributes a case file carries so that ``chaints merge`` needs nothing else."""
    return {
        "case_hash": sc.hash,
        "case_json": case_json(sc.case),
        "study_name": study.name,
        "study": study.text,
        "study_definition": study.definition_json(),
        "sweep_index": list(sc.sweep_index),
        "sweep_coords": json.dumps(sc.coords),
        "petsc_options": list(petsc_args),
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
    """What a study's output folder holds for each case: from the ledger, else the case file."""

    def __init__(self, study: Study) -> None:
        self.study = study
        self.ledger = Ledger(study.output / FOLDER)

    def entry(self, sc: StudyCase) -> Entry | None:
        """The ledger's record of ``sc`` when it still describes the case file on disk."""
        return self.ledger.entry(sc.hash, case_path(self.study, sc))

    def lookup(self, sc: StudyCase) -> tuple[Entry | None, dict[str, Any] | None]:
        """(ledger entry or None, summary or None): where ``sc``'s result is, and what it says.

        The summary has status, reason, metrics, solver statistics and versions;
        None when the case is not done.
        """
        e = self.entry(sc)
        if e is not None:
            return e, self.ledger.summary(e)
        return None, self._file_summary(sc)

    def summary(self, sc: StudyCase) -> dict[str, Any] | None:
        """What :meth:`lookup` says of ``sc`` (None when it is not done)."""
        return self.lookup(sc)[1]

    def _file_summary(self, sc: StudyCase) -> dict[str, Any] | None:
        s = casefile.complete_summary(case_path(self.study, sc))
        if s is None or s["attrs"].get("case_json") != case_json(sc.case):
            return None
        return {**s, "versions": s["attrs"]}

    def done(self, sc: StudyCase) -> bool:
        """True when ``sc`` has a complete case file of exactly this case (ok or failed)."""
        return self.summary(sc) is not None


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
