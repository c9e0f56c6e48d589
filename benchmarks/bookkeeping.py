"""Bookkeeping benchmark: what resume, status, merge and the dataset read of a study's folder.

Measures, for synthetic output folders of N case records (default 10^3, 10^4, 10^5), the
wall time and the bytes read (``/proc/self/io``: ``rchar``, what the process asked the
kernel for; ``read_bytes``, what came from the disk, ~0 with a warm page cache) of:

* ``plan``: what a resume does before it runs anything: ``Results(study)`` and
  ``done(sc)`` for every case (:mod:`chaints.store.folder`);
* ``status``: :func:`chaints.store.status.study_status`;
* ``merge``: :func:`chaints.store.dataset.merge` (the whole ``chaints merge``, reading the
  study included; it rewrites the folder's dataset);
* ``dataset``: :func:`chaints.store.dataset.build` into a temporary file;
* ``read_study``: :func:`chaints.store.folder.read_study` alone (not bookkeeping: it
  expands the study, one validated case per record), timed before each of the others.

Each operation runs in a fresh ``python`` with ``PYTHONPATH=<--tree>``, which precedes the
editable install (the script checks that ``chaints.__file__`` is inside the tree); the
imports are done before the clock starts. Bytes are reported as a fraction of the bytes of
the folder's case files. Numbers are warm-cache: the folders were just written or read.

A folder is built, without integration, by the code being measured (case names and ledger
records differ between versions): a product study of three float keys (opening, n, gap)
whose every case gets a real case file from ``casefile.write`` (NE = 10, 11 frames, the
arrays ``t``, ``tip/position`` and ``support/force`` as in the tests' synthetic files, the
attributes a sweep writes: ``folder.case_attrs`` and versions; ~60 KB and ~70 ms a file),
its ledger record (``LedgerWriter.add``, with ``digest=`` where that exists) and
``study.json``. A product, not one key of N values: every case file stores the study's
definition (every swept value), so one key of 10^5 values would put ~2 MB into each of
10^5 files. Folders are cached in ``--work/<N>`` (default
``/tmp/chaints-bookkeeping/<tag>/<N>``) and reused when complete and built from the same
``chaints/store`` and ``chaints/schema`` sources.

``--real FOLDER`` times, on a folder that ``benchmarks/bookkeeping_study.yaml`` (2,000
cases, NE = 100) was swept into, a no-op resume as a user sees it: the wall of ``mpiexec
-n 2 chaints sweep <study> -o FOLDER --no-progress`` from start to exit, and the start-up
alone (``import chaints.parallel.sweep, petsc4py; from petsc4py import PETSc`` on 2 ranks);
each rank runs under a small launcher that writes its ``/proc/self/io`` at exit.

Run from the repository root with the venv's python (before: the frozen tree; after: the
working tree)::

    .venv/bin/python benchmarks/bookkeeping.py --tree /tmp/before21 --tag before \\
        --records 1000 10000 100000 --jobs 2 --json /tmp/chaints-bookkeeping/before.json
    .venv/bin/python benchmarks/bookkeeping.py --tree /work/main --tag after \\
        --records 1000 10000 100000 --jobs 2 --json /tmp/chaints-bookkeeping/after.json
    .venv/bin/python benchmarks/bookkeeping.py --compare /tmp/chaints-bookkeeping/before.json \\
        /tmp/chaints-bookkeeping/after.json

    # the real study: sweep it once with the before code (--sweep: into an empty FOLDER),
    # then 3 no-op resumes and 3 start-ups; later the same FOLDER with the after code
    .venv/bin/python benchmarks/bookkeeping.py --tree /tmp/before21 --tag before \\
        --real /tmp/chaints-bookkeeping/real --sweep --json /tmp/chaints-bookkeeping/before.json
    .venv/bin/python benchmarks/bookkeeping.py --tree /work/main --tag after \\
        --real /tmp/chaints-bookkeeping/real --json /tmp/chaints-bookkeeping/after.json

Not ``PYTHONPATH=TREE python -m chaints ...`` from the repository root: ``-m`` puts the
current folder first on ``sys.path``, so the working tree's chaints runs whatever
PYTHONPATH says. This script runs every chaints process through itself (``--launch``:
``sys.path[0]`` is benchmarks/), checks ``chaints.__file__`` before anything runs, and
stops a resume whose first line says it has cases to run (SIGINT: the cases done are kept).
Building costs ~70 ms a case file (``casefile.write``) per process: 10^4 took 10 minutes
with ``--jobs 2`` on the shared 2-core machine, 10^5 takes one to three hours; a build that
is stopped resumes where it was (the cases already written and recorded are kept).
The after code's first resume of the real folder also renames its 12-digit case files
(each repeat is reported). ``--ops`` picks operations, ``--repeat`` repeats each,
``--rebuild`` rebuilds cached folders, ``--reuse-stale`` keeps folders built from other
sources, ``--build-only`` builds without measuring.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import math
import os
import shutil
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

HERE = Path(__file__).resolve()
OPS = ("plan", "status", "merge", "dataset")
RESULT = "BOOKKEEPING-RESULT "  # a child's result line on stdout
MARKER = ".bookkeeping.json"  # a complete folder's description
BUILDING = ".bookkeeping-building"  # a folder this script is building (may be removed)
IO_ENV = "BOOKKEEPING_IO"  # the launcher writes each rank's /proc/self/io there
STARTUP_CODE = "import chaints.parallel.sweep, petsc4py; from petsc4py import PETSc"
NE = 10  # synthetic case files: elements ...
T_END, FPS = 0.05, 200.0  # ... and 11 frames
VERSIONS = {
    "petsc_version": "synthetic",
    "petsc4py_version": "synthetic",
    "mpi_library": "synthetic",
    "mpi4py_version": "synthetic",
    "petsc_options": "",
}
SOLVER = {
    "steps": 100,
    "rejected_steps": 1,
    "snes_iterations": 200,
    "ksp_iterations": 200,
    "function_evals": 300,
    "jacobian_evals": 200,
    "wall_time": 0.5,
    "ts_type": "bdf",
    "rtol_effective": 1e-6,
    "atol_effective": 1e-8,
    "atol_velocity_effective": 1e-8,
}


# ------------------------------------------------------------------------ helpers


def read_io() -> dict[str, int]:
    """This process's ``/proc/self/io`` counters (rchar, read_bytes, ...)."""
    with open("/proc/self/io") as fh:
        return {k.strip(): int(v) for k, v in (line.split(":") for line in fh if ":" in line)}


def io_delta(before: dict[str, int], after: dict[str, int]) -> dict[str, int]:
    """rchar and read_bytes between two :func:`read_io`."""
    return {k: after[k] - before[k] for k in ("rchar", "read_bytes")}


def tree_env(tree: Path, **extra: str) -> dict[str, str]:
    """The environment of a child running ``tree``'s code."""
    env = {**os.environ, "PYTHONPATH": str(tree), **extra}
    env.pop("PYTHONSTARTUP", None)
    return env


def check_chaints(tree: Path) -> str:
    """Raise unless this process imports chaints from ``tree``; its ``__file__``."""
    import chaints

    where = Path(chaints.__file__).resolve()
    if not where.is_relative_to(tree.resolve()):
        raise SystemExit(f"bookkeeping: chaints is {where}, not inside --tree {tree}")
    return str(where)


def fingerprint(tree: Path) -> str:
    """sha256 of the sources that name case files and write records (store, schema)."""
    h = hashlib.sha256()
    for sub in ("chaints/store", "chaints/schema"):
        for p in sorted((tree / sub).glob("*.py")):
            h.update(p.relative_to(tree).as_posix().encode() + b"\0" + p.read_bytes())
    return h.hexdigest()[:16]


def git_commit(tree: Path) -> str:
    """``git describe --always --dirty`` of ``tree`` ("" when not a git work tree)."""
    try:
        out = subprocess.run(
            ["git", "-C", str(tree), "describe", "--always", "--dirty"],
            capture_output=True,
            text=True,
            check=True,
        )
    except (OSError, subprocess.CalledProcessError):
        return ""
    return out.stdout.strip()


def factor3(n: int) -> tuple[int, int, int]:
    """Three factors of ``n``, as equal as they come (a product sweep of n cases)."""
    best = (n, 1, 1)
    for a in range(1, round(n ** (1 / 3)) + 2):
        if n % a:
            continue
        m = n // a
        for b in range(a, math.isqrt(m) + 1):
            if m % b == 0 and max(a, b, m // b) < max(best):
                best = (a, b, m // b)
    return best


def study_yaml(n: int) -> str:
    """A product study of ``n`` cases over three float keys (NE = 10, 11 frames)."""
    a, b, c = factor3(n)
    return (
        f"# synthetic bookkeeping study (benchmarks/bookkeeping.py): {n} cases, no integration\n"
        f"title: synthetic bookkeeping folder of {n} cases\n"
        f"base: {{n_elements: {NE}, t_end: {T_END}, fps: {FPS}}}\n"
        "sweep:\n"
        f"  opening: {{start: 0.02, stop: 0.3, num: {c}}}\n"
        f"  n: {{start: 0.0, stop: 1.0, num: {b}}}\n"
        f"  gap: {{start: 1.0e-4, stop: 2.0e-3, num: {a}}}\n"
        f"max_cases: {max(n, 1000000)}\n"
    )


def run_child(args: list[str], tree: Path, timeout: float | None = None) -> dict[str, Any]:
    """Run this script as a child on ``tree``'s code; its result line, parsed."""
    cmd = [sys.executable, str(HERE), "--tree", str(tree), *args]
    proc = subprocess.run(
        cmd, env=tree_env(tree), stdout=subprocess.PIPE, text=True, timeout=timeout
    )
    lines = [line for line in proc.stdout.splitlines() if line.startswith(RESULT)]
    for line in proc.stdout.splitlines():
        if not line.startswith(RESULT):
            print(line, flush=True)
    if proc.returncode != 0 or not lines:
        raise SystemExit(f"bookkeeping: {' '.join(cmd)} exited {proc.returncode}")
    return json.loads(lines[-1][len(RESULT) :])


def emit(result: dict[str, Any]) -> None:
    """A child's result line."""
    print(RESULT + json.dumps(result), flush=True)


# ------------------------------------------------------------------- building (child)


def synthetic_arrays(t: Any, k: int) -> dict[str, Any]:
    """The arrays of a synthetic case file (as tests/test_dataset.py's ``fake_case``): ``t``,
    the tip's position and the support force, those the ledger's series come from. All of
    :data:`chaints.store.casefile.DATASETS` would make casefile.write 1.5 times slower."""
    import numpy as np

    pos = np.stack([0.01 * t, -t - k * 1e-6], axis=1)
    force = np.stack([0.3 + 0 * t, 0.4 + 1e-3 * t], axis=1)
    return {"t": t, "tip/position": pos, "support/force": force}


def build_part(folder: Path, part: int, parts: int, links: bool = False) -> dict[str, Any]:
    """Write the case files and ledger records of cases ``part::parts`` of the folder.

    With ``links`` only the part's first case file is written; the others are hard links
    to it (same size and mtime, so their records describe them): what bookkeeping reads
    is the ledger and the files' identity, and a 10^5 folder builds in a minute instead
    of hours (``casefile.write`` takes ~70 ms). The before code's checksum check then reads
    one file N times (from the page cache): its rchar is as for N files.
    """
    import inspect

    import chaints
    from chaints.schema.quantities import METRICS
    from chaints.schema.study import load_study
    from chaints.store import casefile
    from chaints.store.folder import case_attrs, case_path
    from chaints.store.ledger import FOLDER, Ledger, LedgerWriter

    study = load_study(folder / "synthetic.yaml", output=folder)
    versions = {"chaints_version": chaints.__version__, **VERSIONS}
    # a resumed build: the cases recorded before (file and flushed record) are kept
    recorded = set(getattr(Ledger(folder / FOLDER), "entries", {}))
    ledger = LedgerWriter(folder / FOLDER, versions)
    takes_digest = "digest" in inspect.signature(LedgerWriter.add).parameters
    mine = [
        sc
        for sc in study.cases[part::parts]
        if sc.hash not in recorded or not case_path(study, sc).is_file()
    ]
    t0 = time.perf_counter()
    step = max(1, len(mine) // 10)
    digests = 0
    source: tuple[Path, Any] | None = None
    for i, sc in enumerate(mine, 1):
        path = case_path(study, sc)
        path.parent.mkdir(parents=True, exist_ok=True)
        t = sc.case.frame_times()
        arrays = synthetic_arrays(t, sc.index)
        metrics = {k: float(sc.index) + j / 100 for j, k in enumerate(METRICS)}
        solver = {**SOLVER, "t_reached": float(t[-1])}
        if links and source is not None:
            path.unlink(missing_ok=True)
            os.link(source[0], path)
            written = source[1]
        else:
            written = casefile.write(
                path,
                params=sc.case.resolved(),
                arrays=arrays,
                metrics=metrics,
                solver=solver,
                status="ok",
                reason="",
                extra_attrs={**versions, **case_attrs(study, sc)},
                notes=["synthetic case file (benchmarks/bookkeeping.py)"],
            )
            source = (path, written)
        # a532356's write returns the path; the ledger-only code returns (path, digest)
        where = path
        digest = getattr(written, "digest", None)
        kw = {"digest": digest} if takes_digest and digest else {}
        digests += bool(kw)
        ledger.add(
            sc.hash,
            where,
            "ok",
            "",
            metrics,
            solver,
            casefile.series(arrays),
            **kw,
        )
        if i % step == 0 or i == len(mine):
            dt = time.perf_counter() - t0
            print(
                f"  part {part + 1}/{parts}: {i}/{len(mine)} files, {dt:.0f} s, "
                f"eta {dt / i * (len(mine) - i):.0f} s",
                file=sys.stderr,
                flush=True,
            )
    ledger.flush()
    return {"written": len(mine), "digests": digests, "seconds": time.perf_counter() - t0}


def build_folder(
    folder: Path, n: int, tree: Path, jobs: int, links: bool = False
) -> dict[str, Any]:
    """Write the synthetic folder of ``n`` cases with ``tree``'s code (parts in children;
    ``links``: see :func:`build_part`)."""
    building = {"records": n, "fingerprint": fingerprint(tree), "links": links}
    resume = (folder / BUILDING).exists() and not (folder / MARKER).exists()
    if resume and json.loads((folder / BUILDING).read_text() or "{}") == building:
        print(f"resuming the build of {folder} (a build stopped before)", flush=True)
    elif folder.exists():
        ours = (folder / BUILDING).exists() or (folder / MARKER).exists()
        if not ours and any(folder.iterdir()):
            raise SystemExit(f"bookkeeping: {folder} is not a folder of this script: not removed")
        shutil.rmtree(folder)
    folder.mkdir(parents=True, exist_ok=True)
    (folder / BUILDING).write_text(json.dumps(building))
    (folder / "synthetic.yaml").write_text(study_yaml(n))
    t0 = time.perf_counter()
    procs = [
        subprocess.Popen(
            [sys.executable, str(HERE), "--tree", str(tree), "--op", "build-part"]
            + ["--folder", str(folder), "--part", f"{k}/{jobs}"]
            + (["--links"] if links else []),
            env=tree_env(tree),
            stdout=subprocess.PIPE,
            text=True,
        )
        for k in range(jobs)
    ]
    parts = []
    for p in procs:
        out, _ = p.communicate()
        lines = [line for line in out.splitlines() if line.startswith(RESULT)]
        if p.returncode != 0 or not lines:
            raise SystemExit(f"bookkeeping: building {folder} failed (exit {p.returncode})")
        parts.append(json.loads(lines[-1][len(RESULT) :]))
    info = run_child(["--op", "finish", "--folder", str(folder)], tree)
    info["build_seconds"] = time.perf_counter() - t0
    info["digests"] = sum(p["digests"] for p in parts)
    info["written_now"] = sum(p["written"] for p in parts)  # < n: a resumed build
    info.update(records=n, tree=str(tree), fingerprint=fingerprint(tree), jobs=jobs, links=links)
    (folder / MARKER).write_text(json.dumps(info, indent=1))
    (folder / BUILDING).unlink()
    return info


def finish_folder(folder: Path) -> dict[str, Any]:
    """Child: ``study.json``, and what the folder holds (its case files' bytes)."""
    import chaints
    from chaints.schema.study import load_study
    from chaints.store.folder import case_files, case_path, write_study_file

    study = load_study(folder / "synthetic.yaml", output=folder)
    write_study_file(study)
    files = case_files(folder)
    missing = sum(not case_path(study, sc).is_file() for sc in study.cases)
    if missing or len(files) != len(study.cases):
        raise SystemExit(f"bookkeeping: {folder}: {missing} case files missing")
    return {
        "case_files": len(files),
        "case_bytes": sum(p.stat().st_size for p in files),
        "hash_digits": len(study.cases[0].hash),
        "chaints_version": chaints.__version__,
    }


def ensure_folder(folder: Path, n: int, args: argparse.Namespace) -> dict[str, Any]:
    """The cached folder of ``n`` records, built (again) when absent, incomplete or stale."""
    marker = folder / MARKER
    if marker.exists() and not args.rebuild:
        info = json.loads(marker.read_text())
        fp = fingerprint(args.tree)
        if (
            info.get("records") == n
            and info.get("links", False) == args.links
            and (info.get("fingerprint") == fp or args.reuse_stale)
        ):
            print(f"reusing {folder} (built in {info['build_seconds']:.0f} s)", flush=True)
            return info
        print(f"{folder}: built from other sources ({info.get('fingerprint')} != {fp})")
    print(f"building {folder}: {n} case files and records ({args.jobs} processes)", flush=True)
    info = build_folder(folder, n, args.tree, args.jobs, args.links)
    print(
        f"built {folder} in {info['build_seconds']:.0f} s: {info['case_files']} case files, "
        f"{info['case_bytes'] / 2**20:.1f} MiB, {info['hash_digits']}-digit hashes",
        flush=True,
    )
    return info


# ------------------------------------------------------------------ operations (child)


def measure(folder: Path, op: str) -> dict[str, Any]:
    """Child: time ``op`` on ``folder`` (imports done first); seconds, bytes read."""
    import inspect

    import xarray as xr

    from chaints.store import dataset, status
    from chaints.store import folder as store_folder

    timed: dict[str, Any] = {}

    def clock(name: str, fn: Callable[[], Any]) -> Any:
        io0, t0 = read_io(), time.perf_counter()
        out = fn()
        t1, io1 = time.perf_counter(), read_io()
        timed[name] = {"seconds": t1 - t0, **io_delta(io0, io1)}
        return out

    history = "bookkeeping benchmark"
    if op == "merge":
        assert "history" in inspect.signature(dataset.merge).parameters
        path, study = clock("op", lambda: dataset.merge(folder, history=history))
        done = _count_ok(xr, path)
    else:
        study = clock("read_study", lambda: store_folder.read_study(folder))
        if op == "plan":

            def plan() -> int:
                results = store_folder.Results(study)
                return sum(results.done(sc) for sc in study.cases)

            done = clock("op", plan)
        elif op == "status":
            done = clock("op", lambda: status.study_status(study)).ok
        elif op == "dataset":
            assert "path" in inspect.signature(dataset.build).parameters
            tmp = Path(tempfile.mkdtemp(prefix="bookkeeping-", dir=folder.parent))
            try:
                out = clock("op", lambda: dataset.build(study, history=history, path=tmp / "d.nc"))
                done = _count_ok(xr, out)
            finally:
                shutil.rmtree(tmp)
        else:
            raise SystemExit(f"bookkeeping: unknown operation {op}")
    return {"op": op, "cases": len(study.cases), "done": int(done), **timed}


def _count_ok(xr: Any, path: Path) -> int:
    with xr.open_dataset(path) as ds:
        return int((ds.status.values == "ok").sum())


def synthetic_runs(args: argparse.Namespace) -> list[dict[str, Any]]:
    """Build (or reuse) each folder, then each operation in a fresh child."""
    rows = []
    work = args.work or Path("/tmp/chaints-bookkeeping") / args.tag
    for n in args.records:
        folder = work / str(n)
        info = ensure_folder(folder, n, args)
        if args.build_only:
            continue
        for op in args.ops:
            for rep in range(args.repeat):
                r = run_child(["--op", op, "--folder", str(folder)], args.tree)
                row = {
                    **base_row(args),
                    "kind": "synthetic",
                    "records": n,
                    "op": op,
                    "repeat": rep,
                    "seconds": r["op"]["seconds"],
                    "rchar": r["op"]["rchar"],
                    "read_bytes": r["op"]["read_bytes"],
                    "read_study_seconds": r.get("read_study", {}).get("seconds"),
                    "read_study_rchar": r.get("read_study", {}).get("rchar"),
                    "case_bytes": info["case_bytes"],
                    "case_files": info["case_files"],
                    "build_seconds": info["build_seconds"],
                    "hash_digits": info["hash_digits"],
                    "digests": info.get("digests", 0),
                    "done": r["done"],
                }
                if r["done"] != n:
                    print(f"  warning: {op} on {folder}: {r['done']} of {n} cases done/ok")
                print(
                    f"  N={n} {op}: {row['seconds']:.2f} s, rchar {row['rchar']:,} "
                    f"({100 * row['rchar'] / row['case_bytes']:.1f} % of case-file bytes)",
                    flush=True,
                )
                rows.append(row)
    return rows


def base_row(args: argparse.Namespace) -> dict[str, Any]:
    return {
        "tag": args.tag,
        "tree": str(args.tree),
        "commit": git_commit(args.tree),
        "fingerprint": fingerprint(args.tree),
        "run": args.run,
        "load": os.getloadavg()[0],  # the machine is shared: the 1-minute load at the row
    }


# ------------------------------------------------------------------------- real study


def launch(io_dir: str, argv: list[str]) -> None:
    """Launcher mode: run ``chaints ARGS`` (or ``-c CODE``), write /proc/self/io at exit."""
    import atexit

    rank = next(
        (os.environ[k] for k in ("PMI_RANK", "OMPI_COMM_WORLD_RANK") if k in os.environ), "0"
    )

    def write() -> None:
        mod = sys.modules.get("chaints")
        info = {**read_io(), "chaints": getattr(mod, "__file__", None)}
        Path(io_dir, f"rank-{rank}.json").write_text(json.dumps(info))

    atexit.register(write)  # registered first: runs after mpi4py's finalize
    check_chaints(Path(os.environ["BOOKKEEPING_TREE"]))  # before anything runs
    if argv[:1] == ["-c"]:
        exec(compile(argv[1], "<startup>", "exec"), {"__name__": "__main__"})
        return
    import runpy

    sys.argv = ["chaints", *argv]
    runpy.run_module("chaints", run_name="__main__", alter_sys=True)


def timed_mpi(
    cmd: list[str], args: argparse.Namespace, log: Path, noop: bool = False
) -> dict[str, Any]:
    """Wall of one ``mpiexec`` command (launcher per rank) and rank 0's io.

    ``noop``: a resume that must run nothing; stopped at once (the folder kept as it is)
    when its first line says it has cases to run.
    """
    import re
    import signal

    io_dir = Path(tempfile.mkdtemp(prefix="bookkeeping-io-"))
    full = [str(args.mpiexec), "-n", str(args.ranks), sys.executable, str(HERE), "--launch"]
    full += [str(io_dir), "--", *cmd]
    env = tree_env(args.tree, BOOKKEEPING_TREE=str(args.tree))
    done = None
    t0 = time.perf_counter()
    with open(log, "a") as fh:
        fh.write(f"$ {' '.join(full)}\n")
        fh.flush()
        proc = subprocess.Popen(
            full, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True
        )
        assert proc.stdout is not None
        for line in proc.stdout:
            fh.write(line)
            fh.flush()
            m = re.search(r"(\d+) already done, (\d+) to run", line)
            if m:
                done = int(m.group(1))
                if noop and int(m.group(2)):
                    proc.send_signal(signal.SIGINT)  # chaints stops within a step, keeps all
                    proc.wait()
                    raise SystemExit(f"bookkeeping: not a no-op resume: {line.strip()}")
        proc.wait()
    wall = time.perf_counter() - t0
    ranks = {p.stem: json.loads(p.read_text()) for p in io_dir.glob("rank-*.json")}
    shutil.rmtree(io_dir)
    r0 = ranks.get("rank-0", {})
    where = r0.get("chaints")
    if where and not Path(where).resolve().is_relative_to(args.tree.resolve()):
        raise SystemExit(f"bookkeeping: the ranks imported {where}, not --tree {args.tree}")
    return {
        "seconds": wall,
        "exit": proc.returncode,
        "rchar": r0.get("rchar"),
        "read_bytes": r0.get("read_bytes"),
        "ranks_reported": len(ranks),
        "already_done": done,
    }


def real_runs(args: argparse.Namespace) -> list[dict[str, Any]]:
    """No-op resumes of a finished real sweep, and the start-up alone."""
    folder = args.real.resolve()
    log = (args.work or Path("/tmp/chaints-bookkeeping")) / f"real-{args.tag}.log"
    log.parent.mkdir(parents=True, exist_ok=True)
    rows = []
    sweep = ["sweep", str(args.study.resolve()), "-o", str(folder)]
    if args.sweep and not (folder / "study.json").exists():
        if folder.exists() and any(folder.iterdir()):
            raise SystemExit(f"bookkeeping: {folder} is not empty and has no study.json")
        print(f"sweeping {args.study} into {folder} on {args.ranks} ranks; log {log}", flush=True)
        r = timed_mpi([*sweep, "--progress", "log"], args, log)
        if r["exit"] not in (0, 1):
            raise SystemExit(f"bookkeeping: the sweep exited {r['exit']}; see {log}")
        n = len(list(folder.glob("cases/*/case-*.h5")))
        print(
            f"  swept {n} cases in {r['seconds']:.0f} s: {r['seconds'] * args.ranks / n:.2f} "
            "rank-seconds a case",
            flush=True,
        )
        rows.append({**base_row(args), "kind": "real", "records": n, "op": "sweep", "repeat": 0})
        rows[-1].update(case_files=n, ranks=args.ranks, **r)
        rows[-1]["case_bytes"] = sum(p.stat().st_size for p in folder.glob("cases/*/case-*.h5"))
    if not (folder / "study.json").exists():
        raise SystemExit(f"bookkeeping: {folder} has no study.json: sweep it first (--sweep)")
    files = sorted(folder.glob("cases/*/case-*.h5"))
    case_bytes = sum(p.stat().st_size for p in files)
    print(f"real: {folder}: {len(files)} case files, {case_bytes / 2**20:.0f} MiB; log {log}")
    for what, cmd in (("resume", [*sweep, "--no-progress"]), ("startup", ["-c", STARTUP_CODE])):
        for rep in range(args.repeat):
            r = timed_mpi(cmd, args, log, noop=what == "resume")
            if r["exit"] not in (0, 1):  # 1: the study has failed cases, all recorded
                raise SystemExit(f"bookkeeping: {what} exited {r['exit']}; see {log}")
            rows.append(
                {
                    **base_row(args),
                    "kind": "real",
                    "records": len(files),
                    "op": what,
                    "repeat": rep,
                    "case_bytes": case_bytes,
                    "case_files": len(files),
                    "ranks": args.ranks,
                    **r,
                }
            )
            print(
                f"  {what} {rep + 1}/{args.repeat}: {r['seconds']:.2f} s wall, exit {r['exit']}, "
                f"rank 0 rchar {r['rchar'] or 0:,}",
                flush=True,
            )
        # a resume may rename files (the after code's migration): count them again
        files = sorted(folder.glob("cases/*/case-*.h5"))
    return rows


# ---------------------------------------------------------------------------- tables


def _pct(rchar: float | None, total: float) -> str:
    return "" if rchar is None or not total else f"{100 * rchar / total:.1f}"


def table(rows: list[dict[str, Any]]) -> str:
    """The Markdown table of one run: N x operation."""
    out = [
        "| N | operation | seconds | cases/s | rchar bytes | read_bytes | % of case-file bytes |",
        "|---:|---|---:|---:|---:|---:|---:|",
    ]
    for r in rows:
        n = r["records"]
        if (
            r["kind"] == "synthetic"
            and r.get("read_study_seconds") is not None
            and r["op"] == "plan"
        ):
            rs = r["read_study_seconds"]
            out.append(
                f"| {n} | (read_study) | {rs:.2f} | {n / rs:,.0f} | {r['read_study_rchar']:,} | | |"
            )
        op = r["op"] if r["kind"] == "synthetic" else f"real {r['op']} ({r['ranks']} ranks)"
        rate = f"{n / r['seconds']:,.0f}" if r["op"] != "startup" else ""
        rchar = "" if r.get("rchar") is None else f"{r['rchar']:,}"
        rb = "" if r.get("read_bytes") is None else f"{r['read_bytes']:,}"
        out.append(
            f"| {n} | {op} | {r['seconds']:.2f} | {rate} | {rchar} | {rb} "
            f"| {_pct(r.get('rchar'), r['case_bytes'])} |"
        )
    builds = {r["records"]: r["build_seconds"] for r in rows if r["kind"] == "synthetic"}
    if builds:
        out.append("")
        out.append(
            "Folders built in: " + ", ".join(f"N={n}: {s:.0f} s" for n, s in sorted(builds.items()))
        )
    return "\n".join(out)


def load(path: Path) -> list[dict[str, Any]]:
    return json.loads(path.read_text()) if path.exists() else []


def compare(before: Path, after: Path) -> str:
    """The before/after table: seconds and % bytes side by side, and the speed-up."""

    def latest(rows: list[dict[str, Any]]) -> dict[tuple[str, int, str], list[dict[str, Any]]]:
        """(kind, N, op) -> the rows of the newest run that measured it (its repeats)."""
        newest: dict[tuple[str, int, str], str] = {}
        for r in rows:
            key = (r["kind"], r["records"], r["op"])
            newest[key] = max(newest.get(key, ""), r["run"])
        out: dict[tuple[str, int, str], list[dict[str, Any]]] = {}
        for r in rows:
            key = (r["kind"], r["records"], r["op"])
            if r["run"] == newest[key]:
                out.setdefault(key, []).append(r)
        return out

    a, b = latest(load(before)), latest(load(after))
    tags = (
        next(iter(a.values()))[0]["tag"] if a else "before",
        next(iter(b.values()))[0]["tag"] if b else "after",
    )
    lines = [
        f"| N | operation | {tags[0]} s | {tags[1]} s | speed-up | {tags[0]} % bytes "
        f"| {tags[1]} % bytes |",
        "|---:|---|---:|---:|---:|---:|---:|",
    ]
    order = {op: i for i, op in enumerate((*OPS, "resume", "startup"))}
    for key in sorted(set(a) | set(b), key=lambda k: (k[0] == "real", k[1], order.get(k[2], 9))):
        ra, rb = a.get(key), b.get(key)
        x, y = _fastest(ra), _fastest(rb)
        sx = "" if x is None else " / ".join(f"{r['seconds']:.2f}" for r in ra or [])
        sy = "" if y is None else " / ".join(f"{r['seconds']:.2f}" for r in rb or [])
        speed = f"{x['seconds'] / y['seconds']:.1f}x" if x and y else ""
        px = "" if x is None else _pct(x.get("rchar"), x["case_bytes"])
        py = "" if y is None else _pct(y.get("rchar"), y["case_bytes"])
        op = key[2] if key[0] == "synthetic" else f"real {key[2]}"
        if op == "plan":  # the study's expansion, before each operation: not bookkeeping
            rx, ry = (None if r is None else r.get("read_study_seconds") for r in (x, y))
            cell = ["" if v is None else f"{v:.2f}" for v in (rx, ry)]
            up = f"{rx / ry:.1f}x" if rx and ry else ""
            lines.append(f"| {key[1]} | (read_study) | {cell[0]} | {cell[1]} | {up} | | |")
        lines.append(f"| {key[1]} | {op} | {sx} | {sy} | {speed} | {px} | {py} |")
    lines.append("")
    lines.append("Several seconds: each repeat; the speed-up compares the fastest of each.")
    return "\n".join(lines)


def _fastest(rows: list[dict[str, Any]] | None) -> dict[str, Any] | None:
    return None if not rows else min(rows, key=lambda r: r["seconds"])


# ------------------------------------------------------------------------------ main


def parse(argv: Sequence[str]) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--tree", type=Path, default=Path("/work/main"), help="the code measured")
    p.add_argument("--tag", help="name of this run's column (default: the tree's folder name)")
    p.add_argument("--records", type=int, nargs="+", default=[1000, 10000, 100000])
    p.add_argument("--ops", nargs="+", choices=OPS, default=list(OPS))
    p.add_argument("--repeat", type=int, default=1, help="runs of each operation")
    p.add_argument("--work", type=Path, help="folder cache (default /tmp/chaints-bookkeeping/TAG)")
    p.add_argument("--jobs", type=int, default=1, help="processes building a folder")
    p.add_argument("--rebuild", action="store_true", help="rebuild cached folders")
    p.add_argument(
        "--links",
        action="store_true",
        help="case files as hard links of one per build process (10^5 in a minute)",
    )
    p.add_argument("--reuse-stale", action="store_true", help="reuse folders of other sources")
    p.add_argument("--build-only", action="store_true", help="build the folders, measure nothing")
    p.add_argument("--json", type=Path, help="append the results to this JSON file")
    p.add_argument("--compare", type=Path, nargs=2, metavar=("BEFORE", "AFTER"))
    p.add_argument("--real", type=Path, metavar="FOLDER", help="time no-op resumes of FOLDER")
    p.add_argument("--sweep", action="store_true", help="(--real) sweep the study first")
    p.add_argument(
        "--study", type=Path, default=HERE.parent / "bookkeeping_study.yaml", help="(--real)"
    )
    p.add_argument("--ranks", type=int, default=2, help="(--real) MPI ranks")
    p.add_argument("--mpiexec", type=Path, default=Path(sys.executable).parent / "mpiexec")
    # child modes
    p.add_argument("--op", help=argparse.SUPPRESS)
    p.add_argument("--folder", type=Path, help=argparse.SUPPRESS)
    p.add_argument("--part", help=argparse.SUPPRESS)
    args = p.parse_args(argv)
    args.tree = args.tree.resolve()
    args.tag = args.tag or args.tree.name
    args.run = time.strftime("%Y-%m-%dT%H:%M:%S")  # one id for every row of this invocation
    if args.real is not None and "--repeat" not in argv:
        args.repeat = 3
    return args


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv[:1] == ["--launch"]:  # under mpiexec: --launch IO_DIR -- ARGS
        launch(argv[1], argv[3:])
        return 0
    args = parse(argv)
    if args.compare is not None:
        print(compare(*args.compare))
        return 0
    if args.op is not None:  # a child, on --tree's code
        check_chaints(args.tree)
        if args.op == "build-part":
            k, m = (int(x) for x in args.part.split("/"))
            emit(build_part(args.folder, k, m, args.links))
        elif args.op == "finish":
            emit(finish_folder(args.folder))
        elif args.op == "where":
            emit({"chaints": check_chaints(args.tree)})
        else:
            emit(measure(args.folder, args.op))
        return 0
    where = run_child(["--op", "where"], args.tree)["chaints"]
    plain = subprocess.run(
        [sys.executable, "-c", "import chaints; print(chaints.__file__)"],
        capture_output=True,
        text=True,
        env={k: v for k, v in os.environ.items() if k != "PYTHONPATH"},
    ).stdout.strip()
    print(f"tree {args.tree} ({git_commit(args.tree)}): chaints is {where}")
    print(f"(without PYTHONPATH this python imports {plain or 'no chaints'})", flush=True)
    rows = real_runs(args) if args.real is not None else synthetic_runs(args)
    if rows:
        print()
        print(f"### {args.tag}: {args.tree} ({rows[0]['commit']})")
        print()
        print(table(rows))
    if args.json is not None and rows:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(load(args.json) + rows, indent=1))
        print(f"\nappended {len(rows)} results to {args.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
