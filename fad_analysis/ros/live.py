"""The analysis node's heavy work, run in a worker process so that recording never waits."""

from __future__ import annotations

import importlib
import os
from concurrent.futures import ProcessPoolExecutor
from multiprocessing import get_context
from typing import Any, Mapping

import numpy as np

from fad_analysis.theory.identify import Mode, dominant_mode
from fad_analysis.theory.margins import margins

__all__ = ["background_pool", "warm_modules", "live_margins", "live_mode", "live_track",
           "live_govern"]

BLAS_THREADS = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")
WORKER_NICE = 19  # the lowest CFS priority (`background_pool`)


def warm_modules(params: Mapping[str, Any]) -> tuple[str, ...]:
    """What the worker imports before the run when it will track (and govern): scipy's
    optimisation and statistics, whose import at low priority had taken seconds of the
    first update's wall time."""
    if params["track_every"] <= 0:
        return ()
    return ("fad_analysis.operator.tracking",) + (
        ("fad_analysis.operator.governed",) if params["governor"] else ())


def background_pool(warm: tuple[str, ...] = ()) -> ProcessPoolExecutor:
    """One worker process below everything else the graph runs.

    Its bursts (a live mode fit: 38 ms wall, 74 ms CPU on two BLAS threads) took both
    cores of this 2-core VM, long enough to push a realtime node past its 20 ms stale
    timeout. So the worker gets one BLAS thread (read from the environment when the spawned
    child loads numpy; the parent's BLAS is loaded already and keeps its threads) and
    WORKER_NICE: every thread of a realtime loop node is SCHED_FIFO, which any CFS task
    waits for, and the recorder and the runner (nice 0) outweigh it 68 to 1. Not
    SCHED_IDLE, which it had been: that gave the governor's decisions what the loop left
    between its ticks' wake-ups, a tenth to half of a core, and decisions seconds late
    (BENCHMARKS.md, "The worker at nice 19").
    Spawn, not fork: a forked child would inherit the DDS threads of this process.
    """
    os.environ.update({name: "1" for name in BLAS_THREADS})
    return ProcessPoolExecutor(max_workers=1, mp_context=get_context("spawn"),
                               initializer=_in_background, initargs=(warm,))


def _in_background(warm: tuple[str, ...]) -> None:
    from fad_ros.node_main import die_with_parent
    die_with_parent()
    os.setpriority(os.PRIO_PROCESS, 0, WORKER_NICE)
    for module in warm:  # `warm_modules`: now, before the node subscribes
        importlib.import_module(module)


def live_margins(params: Mapping[str, Any]) -> dict[str, Any]:
    return margins(params)


def live_mode(force_cdr: list[bytes], h: float) -> Mode | None:
    """Dominant mode of a window of serialized WrenchStamped force-sensor messages, read by
    their fixed layout (rosbags' deserializer took 24 ms of the worker's a second); a
    sample that is not one is left out, as in the tracker's windows."""
    from fad_msgs_py.codec import Malformed, decode_force
    force = []
    for blob in force_cdr:
        try:
            force.append(decode_force(blob)[1])
        except Malformed:
            continue
    return dominant_mode(np.array(force), h)


def _window_series(params: Mapping[str, Any], force_cdr: list[bytes],
                   state_cdr: list[bytes], tick: int, origin: int):
    """(t s from `origin`, F_e, y_e) on the ticks both serialized topics hold up to `tick`
    (a tick missing from either is a gap, which the fit names); None when `tick` itself
    was not recorded."""
    from fad_core.tick import period_ns
    from fad_msgs_py.codec import Malformed, decode_force, decode_plant_state
    last = origin + tick * period_ns(params["rate"])

    def decoded(blobs, decode):
        values = {}
        for blob in blobs:
            try:
                stamp, value = decode(blob)[:2]
            except Malformed:
                continue  # a damaged sample: a gap in the window
            if stamp <= last:
                values[stamp] = value
        return values
    force = decoded(force_cdr, decode_force)
    carriage = decoded(state_cdr, decode_plant_state)
    stamps = np.array(sorted(set(force) & set(carriage)), dtype=np.int64)
    if stamps.size == 0 or stamps[-1] != last:
        return None
    return ((stamps - origin) * 1e-9, np.array([force[s] for s in stamps]),
            np.array([carriage[s] for s in stamps]))


NOT_RECORDED = "cannot tell: the window's newest tick was not recorded"


def live_track(params: Mapping[str, Any], force_cdr: list[bytes], state_cdr: list[bytes],
               tick: int, origin: int) -> dict[str, Any]:
    """The operator update for the window that ends with `tick` (ticks counted from the
    stamp `origin`), from serialized force-sensor and carriage-state messages."""
    from fad_analysis.operator.tracking import track
    series = _window_series(params, force_cdr, state_cdr, tick, origin)
    if series is None:
        return {"identifiable": False, "window_s": None, "tick": tick, "reason": NOT_RECORDED}
    return {**track(params, *series, params["KA"]), "tick": tick}


def live_govern(params: Mapping[str, Any], governor, force_cdr: list[bytes],
                state_cdr: list[bytes], tick: int, origin: int):
    """The governor's decision for the window that ends with `tick`, from the state
    `governor` (fad_analysis.operator.governor.Governor) the last decision left: (decision,
    what the window gave, the governor's new state)."""
    from fad_analysis.operator.governed import decide_at
    governor.retune(params)  # the request and band in force (a retune of the controller)
    series = _window_series(params, force_cdr, state_cdr, tick, origin)
    if series is None:
        from fad_core.tick import period_ns
        now = tick * period_ns(params["rate"]) * 1e-9
        return governor.decide(None, now, NOT_RECORDED), {}, governor
    decision, seen = decide_at(params, governor, *series, tick)
    return decision, seen, governor
