"""Issue 8 benchmark: the task queue's coordinator measured here, then replayed at scale.

    .venv/bin/python benchmarks/queue_scale.py            # everything (~17 min on the 2-core box)
    .venv/bin/python benchmarks/queue_scale.py --quick    # fewer tasks and repeats, <= 10^5 cases

1. Case costs: ``chaints sweep`` of studies/n_sweep.yaml, opening_sweep.yaml
   and beadcount_sweep.yaml on 2 ranks; each case's ``wall_time`` from the
   dataset and its estimated cost (the queue's order) from the study.
2. The coordinator (benchmarks/queue_child.py under mpiexec, 2 to 16 ranks,
   oversubscribed above 2): trivially cheap tasks, records of ~100 B and
   ~25 KB, rank 0 only coordinating or also computing in a thread that
   holds the GIL; the queue before issue 8 (benchmarks/queue_baseline.py)
   and now (chaints/parallel/queue.py). Also, in this process: time.sleep as slept,
   how long a thread waits for the GIL after a sleep while another
   computes, and how much an idle polling thread slows the computing one.
3. Check of the simulation (benchmarks/queue_sim.py) against runs on 1, 2, 4
   and 8 ranks of tasks that sleep for resampled case costs (median
   ``--median-ms``), through the real ``run_queue``; and with rank 0's own
   tasks holding the GIL instead of sleeping.
4. Real sweeps (smoke.yaml, n_sweep.yaml) on 1 and 2 ranks with either queue.
5. Projection: parallel efficiency for 64 to 16,384 ranks and 10^3 to 10^6
   cases whose median costs 0.5 s, before and after; the changes one by one;
   rank 0 computing or not on small communicators.

Everything is timed as ratios within this one run; the machine is shared.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import os
import re
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import mpi4py
import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
mpi4py.rc.initialize = False  # chaints.parallel.queue's batch rule only: this process starts no MPI

from benchmarks import queue_sim as sim  # noqa: E402
from chaints.parallel import queue  # noqa: E402

BIN = ROOT / ".venv" / "bin"
STUDIES = ("n_sweep", "opening_sweep", "beadcount_sweep")
BASELINE_POLL, BASELINE_SWITCH = 0.01, 0.005  # the old queue's poll, Python's default interval
CHILD = Path(__file__).resolve().parent / "queue_child.py"


def env() -> dict:
    e = dict(os.environ)
    e["OMP_NUM_THREADS"] = "1"
    return e


def child(ranks: int, timeout: float = 600, **cfg) -> dict:
    """One run of queue_child.py under mpiexec; its JSON result."""
    cmd = [str(BIN / "mpiexec"), "-n", str(ranks), sys.executable, str(CHILD), json.dumps(cfg)]
    p = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, env=env())
    for line in p.stdout.splitlines():
        if line.startswith("RESULT "):
            return json.loads(line[7:])
    raise RuntimeError(f"queue_child failed ({p.returncode}): {p.stderr[-2000:]}")


# --------------------------------------------------------------------------
# 1. case costs


def measured_costs(folder: Path, reuse: bool) -> np.ndarray:
    """Rows (wall s, estimated cost) of every case of the three studies, run on 2 ranks."""
    import xarray as xr

    from chaints.schema.study import load_study

    rows = []
    for name in STUDIES:
        out = folder / name
        nc = out / f"{name}.nc"
        if not (reuse and nc.exists()):
            cmd = [str(BIN / "mpiexec"), "-n", "2", str(BIN / "chaints"), "sweep"]
            cmd += [str(ROOT / "studies" / f"{name}.yaml"), "-o", str(out), "--no-progress"]
            subprocess.run(cmd, capture_output=True, check=True, timeout=1800, env=env())
        estimate = {
            sc.filename: sc.cost for sc in load_study(ROOT / "studies" / f"{name}.yaml").cases
        }
        with xr.open_dataset(nc) as ds:
            walls = ds.wall_time.values.ravel()
            files = [Path(str(f)).name for f in ds.case_file.values.ravel()]
        rows += [(w, estimate[f]) for w, f in zip(walls, files, strict=True)]
        print(f"  {name}: {len(walls)} cases, wall_time {walls.min():.2f} .. {walls.max():.2f} s")
    data = np.array(rows)
    q = np.percentile(data[:, 0], [0, 10, 50, 90, 100]) / np.median(data[:, 0])
    print(
        f"  all {len(data)} cases, cost / median at the 0, 10, 50, 90, 100th percentile: "
        + ", ".join(f"{x:.2f}" for x in q)
    )
    return data


# --------------------------------------------------------------------------
# 2. the coordinator


def gil_wait(switch: float, poll: float, rounds: int = 200) -> float:
    """Extra wall per ``sleep(poll)`` in a thread while another holds the GIL computing."""
    old = sys.getswitchinterval()
    stop = threading.Event()

    def compute() -> None:
        x = 0
        while not stop.is_set():
            x += 1

    def cycles() -> float:
        t = time.perf_counter()
        for _ in range(rounds):
            time.sleep(poll)
        return (time.perf_counter() - t) / rounds

    alone = cycles()
    sys.setswitchinterval(switch)
    th = threading.Thread(target=compute)
    th.start()
    try:
        busy = cycles()
    finally:
        stop.set()
        th.join()
        sys.setswitchinterval(old)
    return busy - alone


def steal(configs: list[tuple[float, float]], rounds: int = 25, seconds: float = 0.25) -> dict:
    """Share of a compute thread's speed taken by an idle coordinator thread polling.

    For each (poll, switch interval), a pure-Python loop runs ``seconds``
    with a thread beside it that sleeps ``poll`` between wake-ups, against
    the loop alone; the segments alternate ``rounds`` times (the machine is
    noisy) and the medians are compared.
    """
    old = sys.getswitchinterval()
    counts: dict = {c: [] for c in [None, *configs]}

    def count() -> int:
        end = time.perf_counter() + seconds
        x = 0
        while time.perf_counter() < end:
            x += 1
        return x

    def idle(poll: float, stop: threading.Event) -> None:
        while not stop.is_set():
            time.sleep(poll)

    for _ in range(rounds):
        for c in counts:
            stop = threading.Event()
            th = None
            if c is not None:
                sys.setswitchinterval(c[1])
                th = threading.Thread(target=idle, args=(c[0], stop))
                th.start()
            counts[c].append(count())
            stop.set()
            if th is not None:
                th.join()
            sys.setswitchinterval(old)
    alone = np.median(counts[None])
    return {c: max(0.0, 1 - np.median(counts[c]) / alone) for c in configs}


def pop_cost(n: int = 1_000_000, pops: int = 1000) -> float:
    """Seconds per element of ``list.pop(0)`` (the baseline's next task) on an ``n``-list."""
    tasks = list(range(n))
    t = time.perf_counter()
    for _ in range(pops):
        tasks.pop(0)
    return (time.perf_counter() - t) / pops / n


def slept(poll: float, rounds: int = 200) -> float:
    """What ``time.sleep(poll)`` takes here."""
    t = time.perf_counter()
    for _ in range(rounds):
        time.sleep(poll)
    return (time.perf_counter() - t) / rounds


def machine(quick: bool) -> tuple[dict, dict, dict, float]:
    """Sleeps as slept, GIL waits, compute thread slowdowns, list.pop(0) (this process)."""
    sleeps = {p: slept(p) for p in (queue.POLL, queue.POLL_SHARED, BASELINE_POLL)}
    gil = {
        queue.SWITCH_INTERVAL: gil_wait(queue.SWITCH_INTERVAL, queue.POLL_SHARED),
        BASELINE_SWITCH: gil_wait(BASELINE_SWITCH, BASELINE_POLL),
    }
    configs = [
        (BASELINE_POLL, BASELINE_SWITCH),
        (queue.POLL_SHARED, queue.SWITCH_INTERVAL),
        (queue.POLL, queue.SWITCH_INTERVAL),
    ]
    steals = steal(configs, rounds=10 if quick else 25)
    print(
        "time.sleep as slept: "
        + ", ".join(f"{1e3 * p:g} ms -> {1e3 * v:.3f} ms" for p, v in sleeps.items())
        + "\nGIL wait after a sleep while another thread computes: "
        + ", ".join(f"switch interval {1e3 * s:g} ms -> {1e3 * v:.2f} ms" for s, v in gil.items())
        + "\ncompute thread slowed by an idle coordinator thread: "
        + ", ".join(
            f"poll {1e3 * p:g} ms, switch {1e3 * s:g} ms -> {100 * v:.1f} %"
            for (p, s), v in steals.items()
        )
    )
    pop = pop_cost()
    print(f"list.pop(0): {1e9 * pop:.2f} ns per element ({1e6 * pop * 1e5:.0f} us at 10^5 tasks)")
    return sleeps, gil, steals, pop


def measure_coordinator(quick: bool) -> list[dict]:
    """Trivially cheap tasks through both queues; one row per run.

    The 2-rank runs with rank 0 only coordinating, which give the
    simulation its service times, are repeated (``repeats``).
    """
    rows = []
    scale = 0.3 if quick else 1.0
    repeats = 1 if quick else 3
    for impl in ("baseline", "new"):
        for root in ("coord", "python"):
            for record in ("100B", "25KB"):
                for ranks in (2, 4, 8, 16):
                    per_worker = (60 if impl == "baseline" else 600) * scale
                    if root == "python":
                        per_worker /= 2
                    cfg = {"kind": "dispatch", "impl": impl, "root": root, "record": record}
                    cfg |= {"tasks": int(per_worker * (ranks - 1)), "root_task": 0.2}
                    if impl == "new":
                        cfg["max_batch"] = 1  # one task per request: the service of one request
                    again = repeats if ranks == 2 and root == "coord" else 1
                    rows += [child(ranks, **cfg) for _ in range(again)]
    # the new queue's batches (forced: the load here is too low to grow them): the
    # service of a request against the records it carries
    for record in ("100B", "25KB"):
        for max_batch in (4, 16):
            cfg = {"kind": "dispatch", "impl": "new", "root": "coord", "record": record}
            cfg |= {"tasks": int(2000 * scale), "max_batch": max_batch, "min_batch": max_batch}
            rows += [child(2, **cfg) for _ in range(repeats)]
    if not quick:
        cfg = {"kind": "dispatch", "impl": "new", "root": "numba", "record": "100B"}
        rows.append(child(2, **cfg, tasks=300, root_task=0.2, max_batch=1))
    return rows


def print_coordinator(rows: list[dict]) -> None:
    print(
        "\n| queue    | rank 0   | record | ranks | k  | requests | requests/s | service median us "
        "| service mean us | rank-0 CPU/request us | worker round trip median us |"
    )
    print(
        "|----------|----------|--------|-------|----|----------|------------|"
        "-------------------|-----------------|-----------------------|-----------------------------|"
    )
    for r in rows:
        cpu = f"{1e6 * r['cpu'] / r['requests']:21.0f}" if r["root"] == "coord" else f"{'-':>21}"
        k = r["results"] / max(1, r["requests"] - r["ranks"] + 1)
        print(
            f"| {r['impl']:<8} | {r['root']:<8} | {r['record']:>6} | {r['ranks']:5d} | "
            f"{k:2.0f} | {r['requests']:8d} | {r['requests'] / r['wall']:10.0f} | "
            f"{1e6 * r['service_med']:17.0f} | {1e6 * r['service_mean']:15.0f} | {cpu} | "
            f"{1e6 * r['rtt_med']:27.0f} |"
        )


def fit(rows: list[dict], gil: dict, sleeps: dict, steals: dict, pop: float) -> dict:
    """The simulation's coordinators, from the rows measured on 2 ranks (no oversubscription).

    A service is the fastest mean over the repeats (noise only adds). Both
    queues serve a request with the same calls, so both get the new queue's
    service times; the baseline's own come out higher on 2 ranks because
    its 10 ms sleeps leave the coordinator cold (caches, clock), which a
    busy coordinator at scale is not. The baseline pays its ``pop(0)``.
    """

    def best(**match) -> float:
        sel = [r["service_mean"] for r in rows if all(r.get(k) == v for k, v in match.items())]
        return float(min(sel))

    two = {"impl": "new", "ranks": 2, "root": "coord", "max_batch": 1}
    service = {rec: best(**two, record=rec) for rec in ("100B", "25KB")}
    out = {"baseline": {"service": service, "per_left": pop}, "new": {"service": service}}
    # each further record of a batch, from the forced batches
    extra = {}
    for rec in ("100B", "25KB"):
        per = {}
        for r in rows:
            if r["impl"] == "new" and r.get("min_batch") and r["record"] == rec:
                k = r["min_batch"]
                more = max(0.0, (r["service_mean"] - service[rec]) / (k - 1))  # noise: >= 0
                per[k] = min(per.get(k, np.inf), more)
        for k, v in per.items():
            print(
                f"  new queue, 2 ranks, {rec} records, {k} per request: service "
                f"{1e6 * service[rec]:.0f} + {k - 1} x {1e6 * v:.1f} us (fastest run)"
            )
        extra[rec] = float(np.mean(list(per.values())))
    out["baseline"] |= {
        "per_record": extra,
        "poll": sleeps[BASELINE_POLL],
        "poll_shared": sleeps[BASELINE_POLL],
        "probes_to_see": 2,
        "switch": BASELINE_SWITCH,
        "gil_wait": gil[BASELINE_SWITCH],
        "steal": steals[BASELINE_POLL, BASELINE_SWITCH],
    }
    out["new"] |= {
        "per_record": extra,
        "poll": sleeps[queue.POLL],
        "poll_shared": sleeps[queue.POLL_SHARED],
        "probes_to_see": 1,
        "switch": queue.SWITCH_INTERVAL,
        "gil_wait": gil[queue.SWITCH_INTERVAL],
        "steal": steals[queue.POLL_SHARED, queue.SWITCH_INTERVAL],
    }
    return out


def coordinator(params: dict, record: str, computes: bool, gil: bool, **kw) -> sim.Coordinator:
    """The sim's coordinator (``params`` from :func:`fit`) with rank 0 computing or not.

    ``gil``: rank 0's tasks hold the GIL; ``kw`` passes on (task overheads).
    """
    p = params
    return sim.Coordinator(
        service=p["service"][record],
        per_record=p["per_record"][record],
        per_left=p.get("per_left", 0.0),
        poll=p["poll_shared"] if computes else p["poll"],
        probes_to_see=p["probes_to_see"],
        gil_wait=p["gil_wait"] if gil else 0.0,
        switch=p["switch"] if gil else float("inf"),
        **kw,
    )


def policy(impl: str, ranks: int, **kw) -> sim.Policy:
    """What each queue does on ``ranks`` ranks (the new one: its defaults unless ``kw``)."""
    if impl == "baseline":
        return sim.Policy(root_computes=True, max_batch=1)
    root = kw.get("root_computes", ranks <= queue.ROOT_COMPUTES_MAX)
    return sim.Policy(root, kw.get("max_batch", queue.MAX_BATCH))


# --------------------------------------------------------------------------
# 3. simulation against measured runs


def check_simulation(
    measured: np.ndarray, params: dict, tasks: int, median: float, repeats: int, folder: Path
) -> None:
    """Sleeping tasks on 1, 2, 4, 8 ranks: measured makespan vs simulated, both queues."""
    rng = np.random.default_rng(8)
    cost, estimate = sim.case_costs(measured, tasks, median, rng)
    order = sim.queue_order(estimate)
    np.save(folder / "costs.npy", cost)
    np.save(folder / "order.npy", order)
    print(
        f"\n{tasks} tasks that sleep, median {1e3 * median:.0f} ms, mean "
        f"{1e3 * cost.mean():.0f} ms, max {1e3 * cost.max():.0f} ms; total "
        f"{cost.sum():.1f} s; {repeats} run(s) each, makespan = mean (min..max)"
    )
    print(
        "| ranks | queue    | rank 0 | measured makespan s | simulated s | sim/measured | "
        "measured efficiency | simulated efficiency | round trip ms: measured | simulated | "
        "poll cycle ms |"
    )
    print(
        "|-------|----------|--------|---------------------|-------------|--------------|"
        "---------------------|----------------------|-------------------------|-----------|"
        "---------------|"
    )
    cases = [(1, "new", "sleep")] + [
        (r, impl, "sleep") for r in (2, 4, 8) for impl in ("baseline", "new")
    ]
    cases += [(r, impl, "python") for r in (2, 8) for impl in ("baseline", "new")]
    for ranks, impl, root in cases:
        cfg = {"kind": "replay", "impl": impl, "root": root}
        cfg |= {"costs": str(folder / "costs.npy"), "order": str(folder / "order.npy")}
        runs = [child(ranks, **cfg) for _ in range(repeats)]
        walls = [r["wall"] for r in runs]
        pol = policy(impl, ranks)
        c = coordinator(params[impl], "100B", pol.root_computes, root == "python")
        if ranks > 1:  # the poll cycle (sleep + GIL wait) as it was in these runs
            cycle = float(np.mean([r["poll_cycle"] for r in runs]))
            c = dataclasses.replace(c, poll=cycle - c.gil_wait)
        over = float(np.mean([r["overshoot"] for r in runs]))
        out = sim.simulate(cost[order], ranks, pol, dataclasses.replace(c, task_overhead=over))
        w = float(np.mean(walls))
        rtt = np.mean([r["rtt_mean"] for r in runs]) if ranks > 1 else 0.0
        cyc = c.poll + c.gil_wait if ranks > 1 else 0.0
        print(
            f"| {ranks:5d} | {impl:<8} | {root:<6} | "
            f"{w:8.3f} ({min(walls):.3f}..{max(walls):.3f}) | "
            f"{out.makespan:11.3f} | {out.makespan / w:12.3f} | "
            f"{cost.sum() / (ranks * w):19.3f} | {out.efficiency:20.3f} | "
            f"{1e3 * rtt:23.2f} | {1e3 * out.round_trip:9.2f} | {1e3 * cyc:13.2f} |"
        )


# --------------------------------------------------------------------------
# 4. real sweeps, old queue and new


def sweep_run(impl: str, ranks: int, study: str, folder: Path) -> tuple[float, float, set[str]]:
    """``chaints sweep`` through a queue: (wall of mpiexec, wall the sweep reports, ranks used)."""
    out = folder / f"{study}_{impl}_{ranks}"
    argv = [str(ROOT / "studies" / f"{study}.yaml"), "-o", str(out), "--restart", "--no-progress"]
    cmd = [str(BIN / "mpiexec"), "-n", str(ranks), sys.executable, str(CHILD)]
    cmd.append(json.dumps({"kind": "sweep", "impl": impl, "argv": argv}))
    t0 = time.perf_counter()
    p = subprocess.run(cmd, capture_output=True, text=True, timeout=1800, env=env())
    wall = time.perf_counter() - t0
    if p.returncode != 0:
        raise RuntimeError(f"sweep failed ({p.returncode}): {p.stderr[-2000:]}")
    reported = re.search(r"wall ([0-9.]+) s on", p.stdout)
    used = set(re.findall(r"\b(rank \d+)\s*$", p.stdout, flags=re.M))
    return wall, float(reported.group(1)) if reported else math.nan, used


def real_sweeps(quick: bool, folder: Path) -> None:
    """smoke.yaml and n_sweep.yaml on 1 and 2 ranks, both queues, interleaved."""
    runs = [("smoke", 2), ("n_sweep", 2)] + ([] if quick else [("n_sweep", 1)])
    repeats = 1 if quick else 2
    print("\nReal sweeps (chaints sweep --restart), old queue and new, interleaved; walls in s")
    print(
        "| study   | ranks | queue    | mpiexec wall (each run) | sweep's own wall | ranks used |"
    )
    print(
        "|---------|-------|----------|-------------------------|------------------|------------|"
    )
    for study, ranks in runs:
        got: dict[str, list] = {"baseline": [], "new": []}
        for _ in range(repeats):
            for impl in got:
                got[impl].append(sweep_run(impl, ranks, study, folder))
        for impl, rs in got.items():
            walls = ", ".join(f"{w:.1f}" for w, _, _ in rs)
            own = ", ".join(f"{r:.1f}" for _, r, _ in rs)
            used = " ".join(sorted(set().union(*(u for _, _, u in rs))))
            print(f"| {study:<7} | {ranks:5d} | {impl:<8} | {walls:>23} | {own:>16} | {used:>10} |")


# --------------------------------------------------------------------------
# 5. projection

# what the queue does, step by step from the baseline to the new defaults:
# (queue whose coordinator is used, rank 0 computes on any size, max_batch)
VARIANTS = {
    "before": ("baseline", True, 1),
    "+ probe twice, poll 1 / 5 ms, no pop(0)": ("new", True, 1),
    "+ rank 0 coordinates only above 16": ("new", None, 1),
    "+ batches (after)": ("new", None, queue.MAX_BATCH),
}


def run_variant(
    cost: np.ndarray, ranks: int, params: dict, variant: str, record: str, slow: float = 1.0
) -> sim.Outcome:
    """One simulated run of a :data:`VARIANTS` entry."""
    impl, root, max_batch = VARIANTS[variant]
    computes = ranks <= queue.ROOT_COMPUTES_MAX if root is None else root
    return simulate(cost, ranks, params[impl], computes, max_batch, record, slow)


def simulate(
    cost: np.ndarray,
    ranks: int,
    params: dict,
    computes: bool,
    max_batch: int,
    record: str,
    slow: float = 1.0,
) -> sim.Outcome:
    """One simulated run (``slow``: the coordinator's service times scaled by this)."""
    p = dict(params)
    for key in ("service", "per_record"):
        p[key] = {k: v * slow for k, v in p[key].items()}
    c = coordinator(p, record, computes, computes)
    c = dataclasses.replace(c, root_slowdown=p["steal"] if computes else 0.0)
    return sim.simulate(cost, ranks, sim.Policy(computes, max_batch), c)


def costs(measured: np.ndarray, n: int) -> np.ndarray:
    """``n`` case costs, median 0.5 s, in the queue's order."""
    cost, estimate = sim.case_costs(measured, n, 0.5, np.random.default_rng(n))
    return cost[sim.queue_order(estimate)]


def project(measured: np.ndarray, params: dict, sizes: list[int], ranks_list: list[int]) -> None:
    """Projected efficiency, median case 0.5 s, before and after."""
    print(
        "\nProjected parallel efficiency (useful work / (ranks x makespan)), median case "
        "0.5 s; records of 25 KB unless marked; 'x4': coordinator 4x slower than measured"
    )
    print(
        "| cases   | ranks | before 100 B | before | after 100 B | after | after x4 | "
        "after: requests | after: coordinator busy |"
    )
    print(
        "|---------|-------|--------------|--------|-------------|-------|----------|"
        "-----------------|-------------------------|"
    )
    after = "+ batches (after)"
    for n in sizes:
        cost = costs(measured, n)
        for ranks in ranks_list:
            cells = [
                run_variant(cost, ranks, params, variant, record, slow)
                for variant, record, slow in (
                    ("before", "100B", 1),
                    ("before", "25KB", 1),
                    (after, "100B", 1),
                    (after, "25KB", 1),
                    (after, "25KB", 4),
                )
            ]
            effs = " | ".join(f"{c.efficiency:.3f}" for c in cells)
            print(
                f"| {n:7d} | {ranks:5d} | {effs} | {cells[3].requests:15d} | "
                f"{cells[3].utilisation:23.3f} |"
            )


def ablation(measured: np.ndarray, params: dict, cases: list[tuple[int, int]]) -> None:
    """What each change buys (25 KB records; coordinator as measured and 4x slower)."""
    print("\nThe changes one after the other, 25 KB records: efficiency (coordinator 4x slower)")
    head = " | ".join(f"{n:.0e} cases, {r:5d} ranks" for n, r in cases)
    print(f"| {'change':<39} | {head} |")
    print("|" + "-" * 41 + "|" + "|".join("-" * 26 for _ in cases) + "|")
    cost = {n: costs(measured, n) for n in {n for n, _ in cases}}
    for variant in VARIANTS:
        cells = []
        for n, ranks in cases:
            one = run_variant(cost[n], ranks, params, variant, "25KB")
            four = run_variant(cost[n], ranks, params, variant, "25KB", slow=4)
            cells.append(f"{one.efficiency:.3f} ({four.efficiency:.3f})")
        print(f"| {variant:<39} | " + " | ".join(f"{c:>24}" for c in cells) + " |")


def root_table(measured: np.ndarray, params: dict) -> None:
    """Rank 0 computing or only coordinating, on small communicators."""
    cost = costs(measured, 10_000)
    print("\nRank 0 computing too (GIL model, rank 0 slowed as measured) or only coordinating,")
    print("10^4 cases, 25 KB records, new queue: efficiency")
    print("| ranks | rank 0 computes | rank 0 coordinates | default     |")
    print("|-------|-----------------|--------------------|-------------|")
    for ranks in (2, 4, 8, 16, 32, 64):
        on, off = (
            simulate(cost, ranks, params["new"], computes, queue.MAX_BATCH, "25KB")
            for computes in (True, False)
        )
        default = "computes" if ranks <= queue.ROOT_COMPUTES_MAX else "coordinates"
        print(f"| {ranks:5d} | {on.efficiency:15.4f} | {off.efficiency:18.4f} | {default:>11} |")


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="fewer tasks and repeats, <= 10^5 cases")
    ap.add_argument("--costs-from", type=Path, help="reuse the three sweeps' datasets here")
    ap.add_argument("--median-ms", type=float, default=30.0, help="median task of the check")
    args = ap.parse_args(argv)
    t0 = time.time()
    print(f"load average {os.getloadavg()[0]:.1f}, {os.cpu_count()} cores")
    with tempfile.TemporaryDirectory(prefix="chaints_queue_") as tmp:
        folder = args.costs_from or Path(tmp)
        print("case costs (chaints sweep on 2 ranks):")
        measured = measured_costs(folder, reuse=args.costs_from is not None)
        sleeps, gil, steals, pop = machine(args.quick)
        rows = measure_coordinator(args.quick)
        print_coordinator(rows)
        params = fit(rows, gil, sleeps, steals, pop)
        for impl, p in params.items():
            left = f" + {1e9 * p['per_left']:.2f} ns per task left" if "per_left" in p else ""
            print(
                f"  sim, {impl}: service {1e6 * p['service']['100B']:.0f} us (100 B record), "
                f"{1e6 * p['service']['25KB']:.0f} us (25 KB){left}, each further record in a "
                f"batch {1e6 * p['per_record']['100B']:.1f} / {1e6 * p['per_record']['25KB']:.1f} "
                "us; "
                f"poll {1e3 * p['poll']:.2f} ms ({1e3 * p['poll_shared']:.2f} ms while rank 0 "
                f"computes), seen after {p['probes_to_see']} probe(s); while rank 0 computes "
                f"holding the GIL: GIL wait {1e3 * p['gil_wait']:.2f} ms per sleep, switch "
                f"{1e3 * p['switch']:g} ms, rank 0 slowed {100 * p['steal']:.1f} %"
            )
        check_simulation(
            measured,
            params,
            150 if args.quick else 300,
            args.median_ms / 1e3,
            1 if args.quick else 2,
            Path(tmp),
        )
        real_sweeps(args.quick, Path(tmp))
    sizes = [1000, 10_000, 100_000] + ([] if args.quick else [1_000_000])
    project(measured, params, sizes, [64, 256, 1024, 4096, 16384])
    big = [] if args.quick else [(1_000_000, 4096), (1_000_000, 16384)]
    ablation(measured, params, [(100_000, 1024), (100_000, 4096), *big])
    root_table(measured, params)
    print(f"\ntotal {time.time() - t0:.0f} s")


if __name__ == "__main__":
    main()
