"""Subscribe to a topic; print its rate as JSON: by arrival time and by header stamp.

Raw (serialized) subscription on the EventsExecutor, so that the probe itself keeps up.
"""

import json
import sys
import time

import numpy as np
import rclpy
from rclpy.experimental.events_executor import EventsExecutor
from rclpy.serialization import deserialize_message

from fad_msgs_py.conversions import stamp_ns
from fad_msgs_py.topics import DATA_QOS, TOPICS

topic, settle, window = sys.argv[1], float(sys.argv[2]), float(sys.argv[3])
rclpy.init()
node = rclpy.create_node("fad_rate_probe")
arrivals, blobs = [], []


def on_message(blob):
    arrivals.append(time.monotonic())
    blobs.append(blob)


node.create_subscription(TOPICS[topic], topic, on_message, DATA_QOS, raw=True)
executor = EventsExecutor()
executor.add_node(node)
deadline = time.monotonic() + settle + window + 30.0
while time.monotonic() < deadline and (not arrivals or
                                       arrivals[-1] - arrivals[0] < settle + window):
    executor.spin_once(timeout_sec=0.05)
t = np.array(arrivals)
stamps = np.array([stamp_ns(deserialize_message(b, TOPICS[topic]).header.stamp)
                   for b in blobs]) * 1e-9
inside = (t >= t[0] + settle) & (t < t[0] + settle + window) if t.size else t
in_stamps = (stamps >= stamps[0] + settle) & (stamps < stamps[0] + settle + window) \
    if stamps.size else stamps
print(json.dumps({"count": int(inside.sum()), "rate_hz": float(inside.sum() / window),
                  "rate_by_stamp_hz": float(in_stamps.sum() / window),
                  "p99_gap_ms": float(np.percentile(np.diff(t[inside]), 99) * 1e3)
                  if inside.sum() > 2 else None}))
executor.shutdown()
node.destroy_node()
rclpy.try_shutdown()
