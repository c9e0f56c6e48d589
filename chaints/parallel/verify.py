"""``chaints verify``: read every case file of an output folder and find the damaged ones.

Resume, ``status`` and ``merge`` believe the ledger's records without opening the case
files (:class:`chaints.store.folder.Results`), so damage that keeps a file's size and
mtime (bit rot, a file swapped for another) shows only when a file is read. This is the
scrub that reads them all: each rank takes every ``size``-th case and compares its file
with the sha256 its ledger record keeps, and its arrays with their Fletcher-32
checksums (:func:`chaints.store.folder.scrub`); rank 0 gathers what they found.

With ``recompute`` the damaged files are moved aside (``case-<hash>.h5.damaged``, kept
for a look) and the sweep is run again on the folder (:func:`chaints.parallel.sweep.run_study`),
which computes them, and any case not done yet, and rebuilds the dataset.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from mpi4py import MPI

from ..schema.study import Study
from ..store.folder import Scrubbed, adopt_short_hashes, case_path, read_study, scrub
from ..store.ledger import FOLDER, Ledger
from .collective import Collective

log = logging.getLogger(__name__)

DAMAGED_SUFFIX = ".damaged"


@dataclass
class Verified:
    """What ``chaints verify`` found in an output folder."""

    output: str
    cases: int
    checked: int  # case files read
    by_digest: int  # of them, compared with their ledger record's sha256
    bytes_read: int
    wall: float
    ranks: int
    damaged: list[dict[str, Any]] = field(default_factory=list)  # index, file, reason
    recomputed: bool = False

    def report(self) -> str:
        """The lines ``chaints verify`` prints."""
        lines = [
            f"chaints verify {self.output}: {self.checked} case files of {self.cases} cases "
            f"read ({self.by_digest} against their ledger digest, "
            f"{self.checked - self.by_digest} by their checksums alone), "
            f"{self.bytes_read / 1e6:.1f} MB in {self.wall:.1f} s on {self.ranks} MPI "
            f"rank{'s' if self.ranks != 1 else ''}"
        ]
        lines += [f"damaged: {d['file']} ({d['reason']})" for d in self.damaged]
        if not self.damaged:
            lines.append("no damaged case file")
        elif self.recomputed:
            lines.append(
                f"{len(self.damaged)} damaged: moved aside (*{DAMAGED_SUFFIX}) and recomputed"
            )
        else:
            lines.append(
                f"{len(self.damaged)} damaged: chaints verify {self.output} --recompute moves "
                f"them aside (*{DAMAGED_SUFFIX}) and recomputes them"
            )
        return "\n".join(lines)


def verify_folder(
    output: str | Path,
    *,
    comm: MPI.Comm | None = None,
    study_file: str | Path | None = None,
    recompute: bool = False,
    petsc_args: list[str] | tuple[str, ...] = (),
) -> Verified:
    """Read every case file of ``output`` and name the damaged ones; collective over ``comm``.

    Parameters
    ----------
    output
        A study's output folder.
    comm
        The ranks that share the files (default ``MPI.COMM_WORLD``); every one calls.
    study_file
        The study file; default: the one the folder stores
        (:func:`chaints.store.folder.read_study`).
    recompute
        Move the damaged files aside and run the sweep again on the folder (needs
        PETSc, :func:`chaints.solver.options.init` called).
    petsc_args
        PETSc options of that sweep.

    Returns
    -------
    Verified
        The counts and the damaged files, the same on every rank.

    Raises
    ------
    chaints.errors.InputError
        ``output`` is not a study's output folder (on every rank).
    """
    t0 = time.perf_counter()
    with Collective(comm, where="verify") as group:
        study = group.decide(lambda: _read(output, study_file))
        mine = study.cases[group.rank :: group.size]
        found: Scrubbed = scrub(study, mine, Ledger(study.output / FOLDER))
        parts = group.comm.gather(found, root=0)
        result = Verified(
            output=str(study.output),
            cases=len(study.cases),
            checked=found.checked,
            by_digest=found.by_digest,
            bytes_read=found.bytes_read,
            wall=0.0,
            ranks=group.size,
        )
        if parts is not None:
            damaged = {i: r for p in parts for i, r in p.damaged.items()}
            result.checked = sum(p.checked for p in parts)
            result.by_digest = sum(p.by_digest for p in parts)
            result.bytes_read = sum(p.bytes_read for p in parts)
            for i in sorted(damaged):
                path = case_path(study, study.cases[i])
                result.damaged.append(
                    {
                        "index": i,
                        "file": path.relative_to(study.output).as_posix(),
                        "reason": damaged[i],
                    }
                )
                log.warning("%s is damaged (%s)", path, damaged[i])
        result = group.share(result)
        again = bool(result.damaged) and recompute
        if again and group.rank == 0:
            for d in result.damaged:
                path = study.output / d["file"]
                path.replace(path.with_name(path.name + DAMAGED_SUFFIX))
        group.barrier()
    if again:
        from .sweep import run_study  # PETSc: only when asked to recompute

        run_study(study, comm=comm, petsc_args=petsc_args, progress="none")
        result.recomputed = True
    result.wall = time.perf_counter() - t0
    return result


def _read(output: str | Path, study_file: str | Path | None) -> Study:
    """Rank 0: the folder's study, its case files of chaints 0.2.0 renamed first."""
    study = read_study(output, study_file)
    adopt_short_hashes(study)
    return study
