"""Record the force sensor in realtime mode; print rate, period jitter and latency as JSON."""

import json
import sys

import numpy as np
import rclpy

from fad_analysis.observer import record_for
from fad_msgs_py.topics import FORCE_SENSOR

seconds = float(sys.argv[1])
rclpy.init()
series = record_for(FORCE_SENSOR, seconds + 1.0, "fad_jitter_probe")
rclpy.try_shutdown()
arrived = series.arrivals[FORCE_SENSOR][500:] * 1e-9  # skip the first half second
stamps = series.stamps[FORCE_SENSOR][500:] * 1e-9
window = stamps < stamps[0] + seconds
jitter = np.abs(np.diff(stamps[window]) - 1e-3) * 1e6  # publish period vs 1 ms
latency = (arrived - stamps)[window] * 1e6  # plant's wall-clock stamp to receipt, same host
print(json.dumps({
    "window_s": seconds, "messages": int(window.sum()),
    "rate_hz": round(float(window.sum() / seconds), 2),
    "period_jitter_p50_us": round(float(np.percentile(jitter, 50)), 1),
    "period_jitter_p99_us": round(float(np.percentile(jitter, 99)), 1),
    "period_jitter_max_us": round(float(jitter.max()), 1),
    "latency_p50_us": round(float(np.percentile(latency, 50)), 1),
    "latency_p99_us": round(float(np.percentile(latency, 99)), 1),
}))
