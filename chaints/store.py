"""A study's output folder: where each case's file goes, which cases are done, stale temporaries.

A case is done when its file is complete (:func:`chaints.casefile.is_complete`)
and stores exactly this case's resolved parameters; failed cases are done
too (their reason is in the file). Nothing here runs a case.
"""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Any

from . import casefile
from .study import Study, StudyCase, case_json

STALE_AGE = 120.0  # seconds: a temporary case file untouched this long is a dead writer's


def case_path(study: Study, sc: StudyCase) -> Path:
    """Where the case file of ``sc`` lives."""
    return study.output / sc.filename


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


def done_summary(study: Study, sc: StudyCase) -> dict[str, Any] | None:
    """The summary (:func:`chaints.casefile.read_summary`) of ``sc``'s file if done, else None."""
    path = case_path(study, sc)
    if not casefile.is_complete(path):
        return None
    try:
        summary = casefile.read_summary(path)
    except (OSError, KeyError, ValueError):
        return None
    return summary if summary["attrs"].get("case_json") == case_json(sc.case) else None


def is_done(study: Study, sc: StudyCase) -> bool:
    """True when ``sc`` has a complete case file of exactly this case (ok or failed)."""
    return done_summary(study, sc) is not None


def clean_stale(study: Study, cases: list[StudyCase]) -> None:
    """Remove temporary files a killed run left for these cases (never another slice's).

    Only files untouched for :data:`STALE_AGE`: a live writer (another sweep
    on the same folder) finishes a file in well under that.
    """
    now = time.time()
    for sc in cases:
        for tmp in study.output.glob(f".{sc.filename}.*.tmp"):
            try:
                if now - tmp.stat().st_mtime > STALE_AGE:
                    tmp.unlink()
            except FileNotFoundError:
                pass
