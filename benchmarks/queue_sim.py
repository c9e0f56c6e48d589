"""A discrete-event simulation of the task queue (chaints/parallel/queue.py), for queue_scale.py.

It replays what the queue does: tasks handed out in the given order (most
expensive first by *estimated* cost), ``k`` per request as
:class:`chaints.parallel.queue.Batcher` decides on simulated time (1 for the
baseline), rank 0 computing tasks itself (one at a time, no messages) or
not, and one coordinator serving requests one at a time in arrival order.
The coordinator is a single server with a service time per request (a
fixed part and a part per further result record carried) that, when no
request is waiting, sleeps a poll interval between probes. Two effects of
the real code are kept:

- MPICH's Iprobe reports a request that arrived during a sleep only on the
  call after the one that took it in (``probes_to_see = 2``); the new queue
  probes twice (``1``).
- While rank 0 also computes in a thread that holds the GIL, the
  coordinator waits ``gil_wait`` for the GIL after each sleep, and when busy
  for a whole switch interval it loses the GIL for one (the compute
  thread's turn).

Case costs come from measured runs (:func:`case_costs`). The numbers that
describe the coordinator are measured by queue_scale.py on this machine.
"""

from __future__ import annotations

import dataclasses
import heapq
import math
from collections import deque

import numpy as np

from chaints.parallel.queue import Batcher


@dataclasses.dataclass(frozen=True)
class Coordinator:
    """How the coordinator behaves, in seconds (measured by queue_scale.py)."""

    service: float  # per request carrying at most one record: recv, next batch, send, on_result
    per_record: float  # per further record in the same request
    poll: float  # one sleep between probes, as slept
    per_left: float = 0.0  # per task not handed out yet (the baseline's list.pop(0) is O(n))
    probes_to_see: int = 1  # probes after a request's arrival until Iprobe reports it
    gil_wait: float = 0.0  # after each sleep, waiting for the GIL (rank 0 computing)
    switch: float = math.inf  # GIL switch interval, if rank 0 computes with the GIL held
    transport: float = 5e-6  # one message, either way
    worker_overhead: float = 20e-6  # per request on the worker (pickle, send, recv)
    task_overhead: float = 0.0  # per task on the worker (e.g. time.sleep's overshoot)
    root_slowdown: float = 0.0  # rank 0's tasks take (1 + this) longer (GIL lost to the thread)


@dataclasses.dataclass(frozen=True)
class Policy:
    """What the queue does: rank 0 computing or not, at most ``max_batch`` tasks per request.

    Batch sizes follow :class:`chaints.parallel.queue.Batcher` (``max_batch = 1``: the
    baseline's one task per request).
    """

    root_computes: bool
    max_batch: int


@dataclasses.dataclass(frozen=True)
class Outcome:
    makespan: float
    efficiency: float  # sum of costs / (ranks * makespan)
    requests: int
    utilisation: float  # coordinator busy time / makespan
    round_trip: float  # mean, from a worker's request to its reply


def simulate(costs: np.ndarray, ranks: int, policy: Policy, coord: Coordinator) -> Outcome:
    """Run ``costs`` (in queue order) on ``ranks`` ranks; the makespan from the first request."""
    n = len(costs)
    work = float(np.sum(costs))
    if ranks == 1:
        span = work + n * coord.task_overhead
        return Outcome(span, work / span, 0, 0.0, 0.0)
    cum = np.concatenate([[0.0], np.cumsum(costs + coord.task_overhead)])
    nxt = 0  # first task not handed out
    batcher = Batcher(ranks - 1 + policy.root_computes, policy.max_batch)
    events: list[tuple[float, int, int, int, int]] = []  # (time, seq, kind, who, value)
    seq = 0
    ARRIVE, WAKE, DONE, REPLY, ROOT = range(5)

    def push(t: float, kind: int, who: int = 0, value: int = 0) -> None:
        nonlocal seq
        seq += 1
        heapq.heappush(events, (t, seq, kind, who, value))

    for w in range(1, ranks):
        push(coord.worker_overhead + coord.transport, ARRIVE, w, 0)
    end = 0.0
    if policy.root_computes and n:
        nxt = 1
        push(costs[0] * (1 + coord.root_slowdown), ROOT)
    queue: deque[tuple[float, int, int]] = deque()  # requests: (arrival, worker, records)
    busy = False
    asleep_since = 0.0  # time of the last probe that found nothing
    wake_at: float | None = None
    cycle = coord.poll + coord.gil_wait
    slice_start = 0.0
    requests = 0
    busy_time = 0.0
    round_trips = 0.0

    def serve(t: float) -> None:
        """The coordinator is free at ``t``: serve the next request, or go to sleep."""
        nonlocal busy, asleep_since, slice_start, nxt, requests, busy_time, round_trips
        if not queue:
            busy, asleep_since = False, t
            return
        if t - slice_start >= coord.switch:  # the compute thread's turn with the GIL
            t += coord.switch
            slice_start = t
        arrival, w, records = queue.popleft()
        k = min(batcher.size(n - nxt), n - nxt)
        s = coord.service + coord.per_record * max(0, records - 1) + coord.per_left * (n - nxt)
        first, nxt = nxt, nxt + k
        if records:
            batcher.served(t, t + s)
        busy, requests, busy_time = True, requests + 1, busy_time + s
        round_trips += t + s + 2 * coord.transport - arrival
        push(t + s, DONE)
        push(t + s + coord.transport, REPLY, w, first * (n + 1) + k)

    while events:
        t, _, kind, who, value = heapq.heappop(events)
        end = max(end, t)
        if kind == ARRIVE:
            queue.append((t, who, value))
            if not busy and wake_at is None:
                probes = math.ceil((t - asleep_since) / cycle) + coord.probes_to_see - 1
                wake_at = asleep_since + max(1, probes) * cycle
                push(wake_at, WAKE)
        elif kind == WAKE:
            wake_at = None
            slice_start = t
            serve(t)
        elif kind == DONE:
            serve(t)
        elif kind == REPLY:
            first, k = divmod(value, n + 1)
            if k:
                t_end = t + coord.worker_overhead + cum[first + k] - cum[first]
                push(t_end + coord.transport, ARRIVE, who, k)
        elif nxt < n:  # ROOT: rank 0's own task ended, it takes the next one
            push(t + costs[nxt] * (1 + coord.root_slowdown), ROOT)
            nxt += 1
    return Outcome(end, work / (ranks * end), requests, busy_time / end, round_trips / requests)


def case_costs(
    measured: np.ndarray, n: int, median: float, rng: np.random.Generator, jitter: float = 0.2
) -> tuple[np.ndarray, np.ndarray]:
    """``n`` (cost, estimated cost) pairs resampled from ``measured`` rows (wall s, estimate).

    Each draw is a measured case with both numbers scaled by the same
    lognormal factor (sigma ``jitter``), so the estimate is as wrong as it
    was for that case; then the costs are scaled to the given median.
    """
    idx = rng.integers(len(measured), size=n)
    f = np.exp(jitter * rng.standard_normal(n))
    cost = measured[idx, 0] * f
    return cost * (median / np.median(cost)), measured[idx, 1] * f


def queue_order(estimate: np.ndarray) -> np.ndarray:
    """Task indices most expensive first by the estimate (chaints.schema.study.by_cost)."""
    return np.argsort(-estimate, kind="stable")
