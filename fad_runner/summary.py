"""The run's summary (printed, or one JSON line) and its --series export."""

from __future__ import annotations

import sys

import numpy as np

from fad_core.tick import tick_count
from fad_core.trajectory import last_second, steady_force
from fad_msgs_py.topics import FORCE_SENSOR, HUMAN_STATE, NODE_NAMES, PLANT_STATE


def summarise(params, series, wall: float, active: float, in_force: dict | None = None
              ) -> dict:
    """The run's summary; its expectations follow `in_force`, the parameters at the end
    (`params`, those it started with, plus the changes the nodes accepted)."""
    start, params = params, params if in_force is None else in_force
    counts = series.counts()
    doc = {"scenario_params": {k: start[k] for k in ("KA", "d1", "d2", "rate", "mode")},
           "messages": counts, "wall_seconds": round(wall, 3),
           "governor": "on" if start["governor"] else "off"}
    changed = {k: v for k, v in params.items() if start.get(k) != v}
    if changed:
        doc["parameter_changes"] = changed  # accepted by the nodes while the run went on
    if params["mode"] == "lockstep":
        ticks = tick_count(params)
        short = {topic: ticks - n for topic, n in counts.items() if n < ticks}
        if short:
            doc["observer_missed"] = short  # of a run that ended early, or samples lost
    # a topic can be absent: a realtime --bag run reads only the carriage state itself, and
    # its bag can be unreadable (the recorder killed before it wrote a chunk)
    if not counts.get(PLANT_STATE):
        return doc
    y = series.values[PLANT_STATE][:, 0]
    doc.update({"final_y_e": float(y[-1]), "target_y_e": params["lift_height"],
                "max_abs_y_e": float(np.max(np.abs(y)))})
    if counts.get(FORCE_SENSOR):
        order = np.argsort(series.stamps[FORCE_SENSOR], kind="stable")
        force = series.values[FORCE_SENSOR][order]
        tail = last_second(series.stamps[FORCE_SENSOR][order])
        doc.update({"steady_force": float(np.mean(force[tail])),
                    "steady_force_window_s": round(float(tail.sum()) / params["rate"], 6),
                    "expected_steady_force": steady_force(params, float(y[-1])),
                    "force_peak_to_peak_last_second": float(np.ptp(force[tail]))})
    if params["mode"] == "lockstep" and active > 0:
        simulated = (series.stamps[PLANT_STATE][-1] - series.stamps[PLANT_STATE][0]) * 1e-9
        doc["real_time_factor"] = round(simulated / active, 3)
    return doc


def series_of_bag(bag, observed):
    """The four data topics of a bag (`fad_analysis.bag.report.BagData`) as the observer's
    Series, for the summary of a run the runner did not read itself: stamps and values;
    the arrivals at the recorder are not kept, so the observer's (`observed`) stand."""
    from fad_analysis.ros.observer import RECORDED, Series
    stamps = {t: np.array(bag.stamps.get(t, []), dtype=np.int64) for t in RECORDED}
    values = {t: np.array(bag.values.get(t, []), dtype=float) for t in RECORDED}
    for topic in (PLANT_STATE, HUMAN_STATE):  # rows, also when empty
        n = len(stamps[topic])
        values[topic] = values[topic].reshape(n, -1) if n else np.zeros((0, 0))
    return Series(stamps, dict(observed.arrivals), values)


def print_summary(doc: dict) -> None:
    counts = ", ".join(f"{t}: {n}" for t, n in doc["messages"].items())
    print(f"messages: {counts}")
    if doc.get("observer_missed") and "error" not in doc:
        missed = ", ".join(f"{t}: {n}" for t, n in doc["observer_missed"].items())
        print(f"warning: the runner's observer missed samples of a complete run ({missed})",
              file=sys.stderr)
    controller = doc.get("health", {}).get(NODE_NAMES["controller"], {})
    if doc.get("governor") == "on":
        print(f"K_A governor on: effective K_A {controller.get('KA_effective', '?')} at the "
              f"controller's last report ({controller.get('governor_reason', 'no decision')}"
              "); every change: fad-analysis bag BAG")
    else:
        print("K_A governor off: K_A is the request alone")
    if doc.get("parameter_changes"):
        print("in force at the end (accepted while running): " + ", ".join(
            f"{k} = {v}" for k, v in doc["parameter_changes"].items()))
    if "final_y_e" in doc:
        print(f"carriage: final y_e = {doc['final_y_e']:.4f} m (target {doc['target_y_e']} m), "
              f"max |y_e| = {doc['max_abs_y_e']:.4f} m")
    if "steady_force" in doc:
        window = doc.get("steady_force_window_s", 1.0)
        over = "the last second" if window >= 1.0 else f"the whole run ({window:g} s)"
        if "safe state" in str(doc.get("error", "")):  # `fad-analysis bag` stops at the trip
            over += ", the safe state's hold included"
        print(f"human force: {doc['steady_force']:.4f} N over {over} (expected "
              f"(W + Kp y_e)/KA = {doc['expected_steady_force']:.4f} N), peak-to-peak "
              f"{doc['force_peak_to_peak_last_second']:.4f} N")
    if "real_time_factor" in doc:
        print(f"real-time factor {doc['real_time_factor']} (simulated time / wall time from the "
              f"first to the last tick; {doc['wall_seconds']} s wall in all)")
    pacing = doc.get("health", {}).get(NODE_NAMES["plant"], {})
    if "waited_ticks" in pacing:
        print(f"realtime pacing (the plant's last report): {pacing['waited_ticks']} ticks "
              f"waited for their answers, {pacing['late_commands']} motor commands and "
              f"{pacing['late_hand_positions']} hand positions came too late and were held, "
              f"{pacing['skipped_ticks']} ticks skipped to catch up with the wall clock")
    if doc.get("peak_rss_mib"):
        print("peak memory (MiB): " + ", ".join(f"{name} {mib:g}" for name, mib
                                                in doc["peak_rss_mib"].items()))


def save_series(series, path: str) -> None:
    """Every recorded sample, with its stamp and arrival time, as one .npz (OSError)."""
    arrays = {}
    for topic, stamps in series.stamps.items():
        key = topic.strip("/").replace("/", "_")
        arrays[f"{key}_stamp_ns"] = stamps
        arrays[f"{key}_arrival_ns"] = series.arrivals[topic]  # at the runner, wall clock
        arrays[key] = series.values[topic]
    with open(path, "wb") as stream:  # np.savez would add ".npz" to a name without it
        np.savez(stream, **arrays)
