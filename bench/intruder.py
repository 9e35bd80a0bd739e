"""How fast the plant catches a short-lived intruder on the motor-command topic.

    python bench/intruder.py [--tries 20] [--mode lockstep|realtime]

Each try starts a graph of its own (the safe state latches), lets it lift, then runs
tests/probes/inject.py sneak 5: five plausible commands 1 ms apart from a second rclpy
publisher that then leaves. Latency: from the intruder's first publish (its wall clock) to
the plant's SAFE STATE log line (the same clock, ROS's log stamp), so it includes the
sample's delivery. Also the time until the intruder saw the fault on /diagnostics. Prints
median and max over the tries, and how the plant named the intruder.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import re
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def one_try(index: int, mode: str) -> dict:
    env = {**os.environ, "ROS_DOMAIN_ID": str(150 + (os.getpid() + index) % 80),
           "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST", "PYTHONPATH": str(ROOT)}
    extra = ["--set", "KA=20", "--set", "stale_timeout=0.5"] if mode == "realtime" else []
    logs = tempfile.mkdtemp(prefix="fad_intruder_")
    runner = subprocess.Popen([sys.executable, str(ROOT / "launch_fad.py"), "--mode", mode,
                               "--duration", "600", "--no-analysis", "--logs", logs, *extra],
                              stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                              env=env, cwd=ROOT)
    err = ""
    try:
        probe = [sys.executable, str(ROOT / "tests" / "probes")]
        subprocess.run([probe[0], f"{probe[1]}/topic_rate.py", "/fad/plant/force_sensor",
                        "1.0", "0.5"], env=env, cwd=ROOT, capture_output=True, timeout=120)
        sneak = subprocess.run([probe[0], f"{probe[1]}/inject.py", "sneak", "5"], env=env,
                               cwd=ROOT, capture_output=True, text=True, timeout=60)
        if sneak.returncode != 0:
            lines = sneak.stderr.strip().splitlines() or ["no output"]
            result = {"noticed_after_s": None, "first_publish_wall": None,
                      "probe_error": lines[-1]}
        else:
            result = json.loads(sneak.stdout.strip().splitlines()[-1])
        try:
            _, err = runner.communicate(timeout=60)
        except subprocess.TimeoutExpired:  # not caught: say so, and go on with the next try
            err = "error: the run did not end within 60 s of the intrusion"
    finally:
        if runner.poll() is None:
            runner.terminate()
            try:
                runner.wait(30)
            except subprocess.TimeoutExpired:  # seen once: spinning in rclpy's teardown
                runner.kill()
                runner.wait()
                err += " (and it ignored SIGTERM for 30 s: killed)"
    plant_log = (Path(logs) / "plant.log").read_text()
    shutil.rmtree(logs)
    trip = re.search(r"\[(\d+\.\d+)\] \[fad_plant\]: SAFE STATE", plant_log)
    named = re.search(r"\[(\d+\.\d+)\] \[fad_plant\]: (?:SAFE STATE|intruder):.*node "
                      r"/intruder", plant_log)
    return {"probe_error": result.get("probe_error"),
            "trip_after_s": float(trip.group(1)) - result["first_publish_wall"]
            if trip and result["first_publish_wall"] else None,
            "named_after_trip_s": float(named.group(1)) - float(trip.group(1))
            if named and trip else None, "noticed_after_s": result["noticed_after_s"],
            "runner_exit": runner.returncode,
            "line": err.strip().splitlines()[-1] if err.strip() else ""}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--tries", type=int, default=20)
    parser.add_argument("--mode", choices=("lockstep", "realtime"), default="lockstep")
    args = parser.parse_args()
    tries = [one_try(i, args.mode) for i in range(args.tries)]
    for t in tries:
        print(json.dumps(t))
    caught = [t["trip_after_s"] for t in tries if t["trip_after_s"] is not None]
    seen = [t["noticed_after_s"] for t in tries if t["noticed_after_s"] is not None]
    by_gid = sum("gid" in t["line"] for t in tries)
    named = [t["named_after_trip_s"] for t in tries if t["named_after_trip_s"] is not None]
    print(f"{args.mode}: tripped {len(caught)}/{len(tries)}; the runner's line gives a gid "
          f"{by_gid}/{len(tries)}; the plant's log names node /intruder {len(named)}/"
          f"{len(tries)}")
    for label, values in (("first publish -> safe state (< 0: tripped when it matched)",
                           caught), ("safe state -> named in the plant's log", named),
                          ("first publish -> report seen by the intruder", seen)):
        if values:
            print(f"  {label}: median {1e3 * statistics.median(values):.1f} ms, min "
                  f"{1e3 * min(values):.1f}, max {1e3 * max(values):.1f} ms")
    return 0


if __name__ == "__main__":
    sys.exit(main())
