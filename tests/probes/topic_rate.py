"""Record one topic in a process of its own; print as JSON its rate (by arrival and by
stamp), how many stamps are off the tick grid and the gaps between ticks it saw."""

import json
import sys

import numpy as np
import rclpy

from fad_analysis.ros.observer import record_for

topic, settle, window = sys.argv[1], float(sys.argv[2]), float(sys.argv[3])
rate = float(sys.argv[4]) if len(sys.argv) > 4 else 1000.0  # the tick rate, for the grid
rclpy.init()
# gives up well inside the test's 60 s, so a silent graph fails the test with a reason
series = record_for(topic, settle + window, "fad_rate_probe", give_up=40.0)
rclpy.try_shutdown()
if series.arrivals[topic].size < 2:
    sys.exit(f"{topic}: {series.arrivals[topic].size} sample(s) in 40 s")
arrived, stamps = series.arrivals[topic] * 1e-9, series.stamps[topic] * 1e-9
by_arrival = (arrived >= arrived[0] + settle) & (arrived < arrived[0] + settle + window)
by_stamp = (stamps >= stamps[0] + settle) & (stamps < stamps[0] + settle + window)
ns = series.stamps[topic]
period = int(round(1e9 / rate))
ticks = (ns - ns[0]) // period
print(json.dumps({"count": int(by_arrival.sum()), "rate_hz": float(by_arrival.sum() / window),
                  "off_grid": int(np.count_nonzero((ns - ns[0]) % period)),
                  "tick_gaps": sorted(set(np.diff(ticks).tolist())),
                  "rate_by_stamp_hz": float(by_stamp.sum() / window),
                  "p99_gap_ms": float(np.percentile(np.diff(arrived[by_arrival]), 99) * 1e3)
                  if by_arrival.sum() > 1 else None}))
