"""The ``history`` line of a dataset: when, which command, on how many ranks (CF ``history``)."""

from __future__ import annotations

import shlex
import sys
from datetime import datetime, timezone


def history_line(argv: list[str] | None = None, size: int = 1) -> str:
    """``<UTC time>: chaints <args>`` (with the rank count when more than one)."""
    now = datetime.now(timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ")
    args = list(sys.argv[1:] if argv is None else argv)
    line = f"{now}: " + shlex.join(["chaints", *args])
    return line + (f" (on {size} MPI ranks)" if size > 1 else "")
