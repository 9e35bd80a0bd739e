"""Tracking the operator over a sliding window (fad_analysis.operator.tracking), on the
per-tick scheme: the lockstep graph's series are bit-identical to it."""

import numpy as np
import pytest

from fad_analysis.operator.tracking import (TrackingFeed, status_of, track, update_due,
                                            window_ticks)
from fad_analysis.operator.spectra import line_spectra
from fad_analysis.theory.sampled import sampled_stability
from fad_analysis.theory.scheme import run_scheme
from fad_msgs_py.params import defaults
from fad_msgs_py.scenarios import load_scenario

# The `identify` scenario's operator (10 s multisine from 5 s), replaced at 35 s.
NEWCOMER = {"Gp": 3.2, "Gv": 0.5, "K": 5.0, "B": 1.2}
P = {**defaults(), **load_scenario("identify"), "track_window": 20.0, "track_every": 5.0,
     "operator_schedule": "35 0 " + " ".join(f"{k}={v}" for k, v in NEWCOMER.items()),
     "duration": 60.0}


@pytest.fixture(scope="module")
def run():
    return run_scheme(P)


def until(run, seconds: float):
    n = int(round(seconds * P["rate"]))
    return run.t[:n], run.force_sensor[:n], run.y_e[:n]


def test_the_window_is_the_newest_whole_periods_past_the_transient():
    assert window_ticks(P, 29_999) is None  # 15 to 30 s: one period only
    assert window_ticks(P, 34_999) == (15_000, 35_000)  # two periods from the transient's end
    assert window_ticks(P, 59_999) == (40_000, 60_000)  # at most track_window: two periods
    assert window_ticks({**P, "track_window": 25.0}, 59_999) == (40_000, 60_000)
    assert window_ticks({**P, "perturb_rms": 0.0}, 59_999) is None
    assert [k for k in range(0, 12_001, 500) if update_due(P, k)] == [5000, 10000]
    assert not any(update_due({**P, "track_every": 0.0}, k) for k in range(0, 20_000, 1000))


def test_the_feed_asks_for_each_update_once_both_topics_have_passed_it():
    feed = TrackingFeed({**P, "track_every": 2.0}, "force", "state")
    asked, start = [], 7_000_000  # realtime: ticks counted from the first stamp seen
    for k in range(9001):
        for topic, tick in (("force", k), ("state", k - 3)):  # the carriage 3 ticks behind
            if tick >= 0:
                due = feed.add(topic, start + tick * 1_000_000, b"%d" % tick)
                if due is not None:
                    asked.append((due, k))
    # each tick update_due names, once, at the sample that brought the slower topic there
    assert asked == [(t, t + 3) for t in range(1, 9001) if update_due(
        {**P, "track_every": 2.0}, t) and t + 3 <= 9000]
    assert feed.window()["state"][-1] == b"8997" and len(feed.window()["force"]) == 9001


def test_a_polynomial_drift_is_taken_away_exactly_and_the_lines_stay():
    p = {**defaults(), **load_scenario("identify"), "perturb_period": 1.0,
         "perturb_low_hz": 1.0, "perturb_start": 3.0, "duration": 7.0}
    run = run_scheme(p)
    window = slice(4000, 7000)
    t, force, y_e = run.t[window], run.force_sensor[window], run.y_e[window]
    tau = t - t[0]
    drifting = (force + 3.0 - 2.0 * tau + 0.7 * tau**2, y_e + 1e-3 * tau - 2e-4 * tau**2)
    clean, moved = (line_spectra(p, t, f, y, drift=2) for f, y in ((force, y_e), drifting))
    # least squares is linear and the drift lies in its span: removed to rounding
    np.testing.assert_allclose(moved.force, clean.force, rtol=0, atol=1e-9 * np.abs(
        clean.force).max())
    np.testing.assert_allclose(moved.theta, clean.theta, rtol=0, atol=1e-9 * np.abs(
        clean.theta).max())
    # on a record without drift the lines are those of the plain DFT, within their noise
    plain = line_spectra(p, t, force, y_e)
    assert np.all(np.abs(clean.force - plain.force)**2 < 9 * plain.noise[:, 0, 0].real)
    # and a drift the plain DFT leaks into every bin buries the lines there
    leaky = line_spectra(p, t, *drifting)
    assert np.median(leaky.snr()) < 0.1 * np.median(clean.snr())


@pytest.mark.slow  # 20 s of CPU: an identification's margins (CI's graph twin stays)
def test_a_window_after_the_swap_holds_the_newcomer(run):
    doc = track(P, *until(run, 60.0))
    assert doc["identifiable"], doc["reason"]
    level, line, values = status_of(doc)  # the /diagnostics status: stable, and sure of it
    assert doc["margins"]["ci95"]["sampled_growth_rate"][1] < 0 and level == "OK"
    assert line.startswith("operator over 40.0-60.0 s: sampled growth ")
    assert values["J"] == f"{doc['estimate']['J']:.6g}" and "K_ci95" in values
    assert doc["window_s"] == [40.0, pytest.approx(59.999)]
    truth = {**P, **NEWCOMER}
    # each determined parameter's 95 % interval holds the truth, or misses it by less than
    # its half-width: seven 95 % intervals of one record all hold in about 70 % of records
    # (J missed by 0.6 % here once the rejected refined minima no longer widened it); their
    # coverage is tests/test_identify_calibration.py's
    for name, value in doc["estimate"].items():
        if value is not None:
            low, high = doc["ci95"][name]
            half = (high - low) / 2
            assert low - half <= truth[name] <= high + half, (name, low, truth[name], high)
    # the margins' growth interval holds the newcomer's true growth, by the transition
    # matrix's eigenvalues at the true parameters
    true_growth = sampled_stability(truth, P["rate"], P["d1"], P["d2"]).growth_rate
    low, high = doc["margins"]["ci95"]["sampled_growth_rate"]
    assert low <= true_growth <= high


@pytest.mark.slow  # the swap's record: 4 s to make
def test_a_window_across_the_swap_cannot_tell(run):
    doc = track(P, *until(run, 40.0))  # 20 to 40 s, the swap at 35 s
    assert doc["window_s"] == [20.0, pytest.approx(39.999)]
    assert not doc["identifiable"] and not any(doc["estimate"].values())  # no number
    assert doc["reason"].startswith("not identifiable")
    assert status_of(doc) == ("WARN", doc["reason"], {"identifiable": "false",
                                                      "window_s": "[20.0, 39.999]"})


def test_before_two_periods_it_says_why():
    t = np.arange(30_000) * 1e-3
    doc = track(P, t, np.zeros_like(t), np.zeros_like(t))
    assert doc == {"identifiable": False, "window_s": None, "reason": "cannot tell: not yet "
                   "two whole periods of the perturbation past its first"}


def test_the_status_level_follows_the_growth_interval():
    def doc(growth, interval):
        return {"identifiable": True, "window_s": [10.0, 30.0], "reason": "",
                "estimate": {"J": 0.1}, "ci95": {"J": [0.09, 0.11]}, "fit": {"p_value": 0.5},
                "margins": {"sampled_growth_rate": growth, "KA": 125.0,
                            "stable_probability": 0.5, "max_stable_KA": {"sampled": 140.0},
                            "stable_KA_bands": [[1.0, 140.0]], "ray_margin": 1.1,
                            "d_c": 0.05, "ci95": {"sampled_growth_rate": interval,
                                                  "ray_margin": [1.0, 1.2],
                                                  "d_c": [0.04, 0.06]}}}
    assert status_of(doc(-1.0, [-1.5, -0.5]))[0] == "OK"  # stable across the interval
    assert status_of(doc(-0.2, [-0.6, 0.3]))[0] == "WARN"  # stable at the centre only
    level, line, values = status_of(doc(0.4, [-0.1, 0.9]))  # grows as identified
    assert level == "ERROR" and "sampled growth +0.400 1/s" in line
    assert values["largest_stable_KA"] == "140.0" and values["confounded"] == "[]"


def test_the_worker_runs_below_everything_the_graph_runs():
    """The analysis node's worker (tracker, governor, margins): an ordinary process at the
    lowest CFS priority, so that every SCHED_FIFO loop thread preempts it and the recorder
    outweighs it, while it still gets the CPU they leave (SCHED_IDLE gave it too little)."""
    import os
    from fad_analysis.ros.live import WORKER_NICE, background_pool
    pool = background_pool()
    try:
        policy = pool.submit(os.sched_getscheduler, 0).result(timeout=60)
        nice = pool.submit(os.getpriority, os.PRIO_PROCESS, 0).result(timeout=60)
    finally:
        pool.shutdown(wait=True)
    assert policy == os.SCHED_OTHER
    assert nice == WORKER_NICE == 19


def test_the_live_mode_reads_the_force_samples_as_they_were_sent():
    """The worker's live mode of serialized force samples, read by their fixed layout, is
    `dominant_mode` of the forces that were encoded (a free decay of the paper's loop at
    12.2 Hz); bytes that are not a force sample are left out."""
    from fad_analysis.ros.live import live_mode
    from fad_analysis.theory.identify import dominant_mode
    from fad_msgs_py.codec import encode_force
    from fad_msgs_py.conversions import FORCE_SENSOR_FRAME
    t = np.arange(3000) * 1e-3
    force = 2.0 + 0.3 * np.exp(-1.15 * t) * np.sin(2 * np.pi * 12.2 * t)
    blobs = [encode_force(int(k * 1e6), float(f), FORCE_SENSOR_FRAME)
             for k, f in enumerate(force)]
    expected = dominant_mode(force, 1e-3)
    assert expected is not None and abs(expected.frequency_hz - 12.2) < 0.05
    assert live_mode(blobs, 1e-3) == expected
    assert live_mode(blobs[:1500] + [b"\x00\x01 not a sample"] + blobs[1500:], 1e-3) == expected
