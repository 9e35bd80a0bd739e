"""How fast the plant catches a short-lived intruder on the motor-command topic.

    python bench/intruder.py [--tries 20] [--mode lockstep|realtime]

Each try starts a graph of its own (the safe state latches), lets it lift, then runs
tests/probes/inject.py sneak 5: five plausible commands 1 ms apart from a second rclpy
publisher that then leaves. Latency: from the intruder's first publish (its wall clock) to
the plant's SAFE STATE log line (the same clock, ROS's log stamp), so it includes the
sample's delivery. Also the time until the intruder saw the fault on /diagnostics, and the
carriage's drift from the held position over the hold (from the trip, the plant's
`tripped_at`, to the end of the run): against the hold replayed through the carriage model
from the trip state with the recorded hand (`fad_plant_sim.hold_replay`), and against the
offset the hold comes to rest at for the push at the end, F_e / safe_stiffness
(M ye'' + Kf ye' = F_A + F_e - W with F_A = W - B_s ye' - K_s (ye - y_0)). Prints median
and max over the tries, and how the plant named the intruder.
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
import time
from pathlib import Path

import numpy as np

from fad_core.tick import period_ns
from fad_msgs_py.params import defaults
from fad_plant_sim.hold_replay import replay_hold

ROOT = Path(__file__).resolve().parents[1]


def one_try(index: int, mode: str) -> dict:
    env = {**os.environ, "ROS_DOMAIN_ID": str(150 + (os.getpid() + index) % 80),
           "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST", "PYTHONPATH": str(ROOT)}
    extra = ["--set", "KA=20", "--set", "stale_timeout=0.5"] if mode == "realtime" else []
    logs = tempfile.mkdtemp(prefix="fad_intruder_")
    series = Path(logs) / "run.npz"
    runner = subprocess.Popen([sys.executable, str(ROOT / "launch_fad.py"), "--mode", mode,
                               "--duration", "600", "--no-analysis", "--logs", logs, "--json",
                               "--series", str(series), *extra],
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                              env=env, cwd=ROOT)
    out = err = ""
    exited_wall = None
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
            out, err = runner.communicate(timeout=60)
            exited_wall = time.time()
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
    drift = hold_drift(out, series)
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
            "exit_after_trip_s": exited_wall - float(trip.group(1))
            if trip and exited_wall else None, **drift,
            "line": err.strip().splitlines()[-1] if err.strip() else ""}


def hold_drift(summary_json: str, series: Path) -> dict:
    """Over the hold (the trip to the end of the run): the carriage's speed at the trip,
    its largest offset from the held position (m), the largest difference from the hold
    replayed through the carriage model with the recorded hand (`replay_hold`), and
    F_e / safe_stiffness at the end, the offset a hold against that push comes to rest at."""
    lines = summary_json.strip().splitlines()
    plant = json.loads(lines[-1])["health"]["fad_plant"] if lines else {}
    if "tripped_at" not in plant or not series.exists():
        return {"hold_max_drift_m": None}
    recorded, params = np.load(series), defaults()  # the bench sets no hold parameter
    # the state it tripped at (the newest at tripped_at) and every later one, on the
    # stamps both plant topics reached the observer with (realtime can lose a few)
    stamps = {topic: recorded[f"fad_plant_{topic}_stamp_ns"]
              for topic in ("joint_states", "force_sensor")}
    common = np.intersect1d(*stamps.values())
    trip_ns = float(plant["tripped_at"]) * 1e9 + 1e3
    if not np.any(common <= trip_ns):
        return {"hold_max_drift_m": None}
    hold = common[common >= common[common <= trip_ns].max()]
    carriage = recorded["fad_plant_joint_states"][np.isin(stamps["joint_states"], hold)]
    push = recorded["fad_plant_force_sensor"][np.isin(stamps["force_sensor"], hold)]
    offset = carriage[:, 0] - float(plant["held_position"])
    # the replay steps one period a sample: not for a realtime hold that skipped ticks,
    # nor for a lone sample (the observer lost the rest)
    period = period_ns(params["rate"])
    difference = float(np.abs(replay_hold(params, *carriage.T, push)
                              - carriage[:, 0]).max()) \
        if len(hold) > 1 and np.all(np.diff(hold) == period) else None
    return {"tripped_at_s": float(plant["tripped_at"]),
            "speed_at_trip_m_s": float(carriage[0, 1]),
            "hold_s": (hold[-1] - hold[0]) * 1e-9,
            "hold_max_drift_m": float(np.abs(offset).max()),
            "hold_end_drift_m": float(offset[-1]),
            "replay_max_difference_m": difference,
            "rest_offset_m": float(push[-1] / params["safe_stiffness"])}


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
    by_name = sum("node /intruder" in t["line"] for t in tries)
    named = [t["named_after_trip_s"] for t in tries if t["named_after_trip_s"] is not None]
    held = [t for t in tries if t["hold_max_drift_m"] is not None]
    exits = [t["exit_after_trip_s"] for t in tries if t["exit_after_trip_s"] is not None]
    print(f"{args.mode}: tripped {len(caught)}/{len(tries)}; the runner's line gives a gid "
          f"{by_gid}/{len(tries)}, names node /intruder {by_name}/{len(tries)}; the plant's "
          f"log names it {len(named)}/{len(tries)}")
    for label, values in (("first publish -> safe state (< 0: tripped when it matched)",
                           caught), ("safe state -> named in the plant's log", named),
                          ("first publish -> report seen by the intruder", seen),
                          ("safe state -> the runner's exit", exits)):
        if values:
            print(f"  {label}: median {1e3 * statistics.median(values):.1f} ms, min "
                  f"{1e3 * min(values):.1f}, max {1e3 * max(values):.1f} ms")
    for label, key in (("largest drift from the held position over the hold",
                        "hold_max_drift_m"), ("|F_e| / safe_stiffness at the end (rest offset)",
                                              "rest_offset_m")):
        values = [abs(t[key]) for t in held]
        if values:
            print(f"  {label}: median {1e3 * statistics.median(values):.2f} mm, max "
                  f"{1e3 * max(values):.2f} mm ({len(values)} tries)")
    if held:
        replayed = [t["replay_max_difference_m"] for t in held
                    if t["replay_max_difference_m"] is not None]
        print("  largest |recorded - replayed hold|: "
              + (f"{max(replayed):.1e} m ({len(replayed)} tries" if replayed else "(no try")
              + f"; {len(held) - len(replayed)} with skipped ticks or one sample in the hold, "
              "not replayed)")
        speeds = [abs(t["speed_at_trip_m_s"]) for t in held]  # the drift grows with it
        print(f"  |ye'| at the trip: median {statistics.median(speeds):.3f} m/s, max "
              f"{max(speeds):.3f} m/s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
