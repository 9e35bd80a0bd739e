"""Record the force sensor of a realtime run in a process of its own; print as JSON the
ticks per second by stamp (stamps are the ticks' nominal times, so a skipped tick is a
missing stamp), how many arrived within a tick of their time, and the latency."""

import json
import sys

import numpy as np
import rclpy

from fad_analysis.ros.observer import record_for
from fad_msgs_py.topics import FORCE_SENSOR

seconds = float(sys.argv[1])
rclpy.init()
# give_up counts from this probe's start, and the graph's start-up (discovery, the plant
# waiting for its peers) takes seconds: with record_for's default of 60 s a 60 s window
# lost its last ~5 s, which read as 930 ticks/s (BENCHMARKS.md of 2026-12-15)
series = record_for(FORCE_SENSOR, seconds + 1.0, "fad_jitter_probe", give_up=seconds + 60.0)
rclpy.try_shutdown()
arrived = series.arrivals[FORCE_SENSOR][500:]  # skip the first half second
stamps = series.stamps[FORCE_SENSOR][500:]
window = stamps < stamps[0] + seconds * 1e9
latency = (arrived - stamps)[window] * 1e-3  # nominal tick time to receipt, same host (us)
print(json.dumps({
    "window_s": seconds, "messages": int(window.sum()),
    "ticks_per_s_by_stamp": round(float(window.sum() / seconds), 2),
    "on_schedule_per_s": round(float(np.sum(latency <= 1000.0) / seconds), 2),
    "latency_p50_us": round(float(np.percentile(latency, 50)), 1),
    "latency_p99_us": round(float(np.percentile(latency, 99)), 1),
    "latency_max_us": round(float(latency.max()), 1),
}))
