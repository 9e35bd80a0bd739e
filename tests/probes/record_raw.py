"""Record the raw bytes of some topics in a process of its own until none came for QUIET
seconds after the first (or 40 s with none), or, with QUIET `eof`, until its standard input
closes and then none came for 0.5 s; print per topic the count and a SHA-256 of the bytes
in arrival order. (`eof`: a writer that exits once every reader acknowledged its samples
closes it; a quiet window can end while a missed sample waits for its writer's next
heartbeat, 3 s in Fast DDS by default.)"""

import hashlib
import json
import sys
import threading
import time

import rclpy

from fad_msgs_py.topics import TOPICS, qos_of

until_eof = sys.argv[1] == "eof"
quiet, topics = 0.5 if until_eof else float(sys.argv[1]), sys.argv[2:]
closed = threading.Event()
if until_eof:
    threading.Thread(target=lambda: (sys.stdin.read(), closed.set()), daemon=True).start()
rclpy.init()
node = rclpy.create_node("fad_raw_probe")
seen = {topic: [0, hashlib.sha256()] for topic in topics}
last = [None]


def reader(topic):
    def record(blob: bytes) -> None:
        seen[topic][0] += 1
        seen[topic][1].update(blob)
        last[0] = time.monotonic()
    return record


for topic in topics:
    node.create_subscription(TOPICS[topic], topic, reader(topic), qos_of(topic), raw=True)
give_up = time.monotonic() + 40.0
if until_eof:
    while not closed.is_set():
        rclpy.spin_once(node, timeout_sec=0.05)
    last[0] = time.monotonic()  # then until none came for `quiet`
while (last[0] is None and time.monotonic() < give_up) or \
        (last[0] is not None and time.monotonic() - last[0] < quiet):
    rclpy.spin_once(node, timeout_sec=0.05)
print(json.dumps({topic: [n, digest.hexdigest()] for topic, (n, digest) in seen.items()}))
node.destroy_node()
rclpy.try_shutdown()
