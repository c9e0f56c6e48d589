"""When the batch job this process runs in will be ended, so a rank starts no case it cannot finish.

``CHAINTS_END_TIME`` (seconds since the epoch) wins; inside a Slurm job the
end time is asked of ``squeue``; elsewhere there is none. ``CHAINTS_END_MARGIN``
(seconds, default 60) is kept free at the end: a requeue script that is
signalled 300 s early sets it to at least 300.
"""

from __future__ import annotations

import os
import subprocess
import time

DEFAULT_MARGIN = 60.0


def end_time() -> float | None:
    """Seconds since the epoch at which this job must have stopped computing, or None.

    Returns
    -------
    float or None
        ``CHAINTS_END_TIME``, else the Slurm job's end from ``squeue``, minus
        ``CHAINTS_END_MARGIN`` seconds; None outside a batch job with a limit.
    """
    given = os.environ.get("CHAINTS_END_TIME")
    end: float | None
    if given:
        end = float(given)
    else:
        end = _slurm_end_time()
        if end is None:
            return None
    return end - float(os.environ.get("CHAINTS_END_MARGIN", DEFAULT_MARGIN))


def _slurm_end_time() -> float | None:
    job = os.environ.get("SLURM_JOB_ID")
    if not job:
        return None
    try:
        out = subprocess.run(
            ["squeue", "-h", "-j", job, "-o", "%e"],
            capture_output=True,
            text=True,
            timeout=30,
            check=True,
        ).stdout.strip()
        return time.mktime(time.strptime(out, "%Y-%m-%dT%H:%M:%S"))
    except (OSError, subprocess.SubprocessError, ValueError):
        return None  # no limit known (squeue missing, UNLIMITED, ...): run every case
