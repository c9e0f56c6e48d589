"""What is left of a study: done, failed and remaining cases, and the core-hours still needed.

``chaints status OUTPUT_DIR`` runs nothing: it reads the output folder
(:class:`chaints.store.folder.Results`, the ledger first) and prices the remaining
cases by their estimated cost at the seconds per cost unit this study's
finished cases took (:func:`chaints.schema.study.seconds_per_cost`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from itertools import islice
from pathlib import Path

from ..schema.quantities import SOLVER_STATS
from ..schema.study import Study, seconds_per_cost
from .folder import Results
from .ledger import Entry


@dataclass
class StudyStatus:
    """Counts and core-hours of one study's output folder."""

    study: str
    output: str
    cases: int
    ok: int
    failed: int
    remaining: int
    done_core_hours: float
    remaining_core_hours: float
    seconds_per_cost: float
    calibrated_on: int  # finished cases behind seconds_per_cost (0: the built-in guess)
    failures: list[dict[str, str]] = field(default_factory=list)  # the first few, with reasons


def study_status(study: Study, max_failures: int = 20) -> StudyStatus:
    """Read ``study``'s output folder and count what is done and what is left.

    Parameters
    ----------
    study
        The study, with its output folder (:func:`chaints.store.folder.read_study`).
    max_failures
        How many failed cases to list with their reasons.

    Returns
    -------
    StudyStatus
        The counts, the core-hours spent and left, and the first failures.
    """
    results = Results(study, damaged_action="not counted as done")
    found = [results.locate(sc) for sc in study.cases]
    entries = [(sc, x) for sc, x in zip(study.cases, found, strict=True) if isinstance(x, Entry)]
    # the ledger's records as arrays, one read of each ledger file ...
    got = results.ledger.gather([e for _, e in entries])
    wall = got["stats"][:, list(SOLVER_STATS).index("wall_time")]
    done = [
        (sc, str(st), str(why), w)
        for (sc, _), st, why, w in zip(
            entries, got["status"].tolist(), got["reason"].tolist(), wall.tolist(), strict=True
        )
    ]
    # ... and the summaries of the case files read
    for sc, s in zip(study.cases, found, strict=True):
        if isinstance(s, dict):
            w = s["solver"].get("wall_time", math.nan)
            done.append((sc, str(s["status"]), str(s["reason"]), float(w)))
    done.sort(key=lambda d: d[0].index)
    remaining = [sc for sc, s in zip(study.cases, found, strict=True) if s is None]
    ok = sum(d[1] == "ok" for d in done)
    failed = len(done) - ok
    samples = [(sc.cost, w) for sc, _, _, w in done if math.isfinite(w)]
    done_seconds = sum(w for _, w in samples)
    bad = ((sc, why) for sc, st, why, _ in done if st != "ok")
    failures = [{"case": sc.label(), "reason": why} for sc, why in islice(bad, max_failures)]
    rate = seconds_per_cost(samples)
    return StudyStatus(
        study=study.name,
        output=str(study.output),
        cases=len(study.cases),
        ok=ok,
        failed=failed,
        remaining=len(remaining),
        done_core_hours=done_seconds / 3600,
        remaining_core_hours=sum(sc.cost for sc in remaining) * rate / 3600,
        seconds_per_cost=rate,
        calibrated_on=len(samples),
        failures=failures,
    )


def format_status(st: StudyStatus) -> str:
    """The human-readable report of :func:`study_status`, as ``chaints status`` prints it.

    Parameters
    ----------
    st
        What :func:`study_status` found.

    Returns
    -------
    str
        Several lines, without the last newline.
    """
    basis = (
        f"{st.calibrated_on} finished cases"
        if st.calibrated_on
        else "the built-in guess (no case finished yet)"
    )
    lines = [
        f"study {st.study} in {Path(st.output)}: {st.cases} cases",
        f"  done       {st.ok + st.failed:>8}  ({st.ok} ok, {st.failed} failed), "
        f"{st.done_core_hours:.3g} core-hours",
        f"  remaining  {st.remaining:>8}  about {st.remaining_core_hours:.3g} core-hours "
        f"({st.seconds_per_cost:.3g} s per cost unit, from {basis})",
    ]
    lines += [f"  failed: {f['case']}: {f['reason']}" for f in st.failures]
    if st.failed > len(st.failures):
        lines.append(f"  ({st.failed - len(st.failures)} more failed cases)")
    return "\n".join(lines)
