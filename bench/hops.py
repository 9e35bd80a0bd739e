"""Per-hop latency of a realtime run, from the runner's `--series` file.

Every realtime message is stamped with its tick's nominal time on the wall clock (the
human's answer one tick later), and the runner's observer notes when it received each one, on the
same host's clock. So for each tick: stamp -> force sample received is one hop (plant ->
runner), stamp -> motor command received two (plant -> controller -> runner), stamp ->
hand position received two (plant -> human -> runner), each including the answering node's
own work.
"""

from __future__ import annotations

import numpy as np

PERIOD_NS = 1_000_000  # 1 kHz


def _percentiles(delays_ns) -> dict[str, float | None]:
    us = np.asarray(delays_ns, dtype=float) * 1e-3
    if not us.size:  # nothing answered (a run too short for a late-starting node)
        return {"p50_us": None, "p99_us": None, "max_us": None}
    return {"p50_us": round(float(np.percentile(us, 50))),
            "p99_us": round(float(np.percentile(us, 99))), "max_us": round(float(us.max()))}


def _answered(series, topic: str, stamps: np.ndarray, offset_ns: int) -> np.ndarray:
    arrival = dict(zip(series[f"{topic}_stamp_ns"].tolist(),
                       series[f"{topic}_arrival_ns"].tolist()))
    return np.array([arrival[s + offset_ns] - s for s in stamps.tolist()
                     if s + offset_ns in arrival])


def hop_latencies(series) -> dict[str, dict[str, float]]:
    stamps = series["fad_plant_force_sensor_stamp_ns"]
    sensor = series["fad_plant_force_sensor_arrival_ns"] - stamps
    return {
        "plant -> runner (force sample)": _percentiles(sensor),
        "plant -> controller -> runner (motor command)":
            _percentiles(_answered(series, "fad_controller_motor_force", stamps, 0)),
        "plant -> human -> runner (hand position)":
            _percentiles(_answered(series, "fad_human_joint_states", stamps, PERIOD_NS)),
    }
