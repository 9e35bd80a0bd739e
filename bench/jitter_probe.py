"""Subscribe to the force sensor in realtime mode; report rate, jitter and latency as JSON."""

import json
import sys
import time

import numpy as np
import rclpy
from rclpy.experimental.events_executor import EventsExecutor
from rclpy.serialization import deserialize_message

from fad_msgs_py.conversions import stamp_ns
from fad_msgs_py.topics import DATA_QOS, FORCE_SENSOR, TOPICS

seconds = float(sys.argv[1])
rclpy.init()
node = rclpy.create_node("fad_jitter_probe")
arrivals, blobs = [], []


def on_message(blob):
    arrivals.append(time.time_ns())
    blobs.append(blob)


node.create_subscription(TOPICS[FORCE_SENSOR], FORCE_SENSOR, on_message, DATA_QOS, raw=True)
executor = EventsExecutor()
executor.add_node(node)
deadline = time.monotonic() + seconds + 60
while time.monotonic() < deadline and (len(arrivals) < 2 or
                                       (arrivals[-1] - arrivals[0]) * 1e-9 < seconds + 1.0):
    executor.spin_once(timeout_sec=0.05)
arrived = np.array(arrivals[500:]) * 1e-9  # skip the first half second
stamps = np.array([stamp_ns(deserialize_message(b, TOPICS[FORCE_SENSOR]).header.stamp)
                   for b in blobs[500:]]) * 1e-9
window = stamps < stamps[0] + seconds
periods = np.diff(stamps[window])
latency = (arrived - stamps)[window]  # stamp (plant's wall clock) to receipt, same host
jitter = np.abs(periods - 1e-3) * 1e6
print(json.dumps({
    "window_s": seconds, "messages": int(window.sum()),
    "rate_hz": round(float(window.sum() / seconds), 2),
    "period_jitter_p50_us": round(float(np.percentile(jitter, 50)), 1),
    "period_jitter_p99_us": round(float(np.percentile(jitter, 99)), 1),
    "period_jitter_max_us": round(float(jitter.max()), 1),
    "latency_p50_us": round(float(np.percentile(latency, 50) * 1e6), 1),
    "latency_p99_us": round(float(np.percentile(latency, 99) * 1e6), 1),
}))
executor.shutdown()
node.destroy_node()
rclpy.try_shutdown()
