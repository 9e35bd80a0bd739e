"""What live tracking costs a realtime run (by hand; issue 28).

    python bench/tracking.py [--repeats N] [--seconds S] [--every S] [--window S]

Each repeat runs, interleaved, realtime `identify` (its perturbation and noise) with
`--bag` for S seconds without tracking and with `track_every`; for each: the plant's late
answers and skipped ticks, whether it ended in a safe state, and, with tracking, how many
updates the bag holds and their latency (the wall time the node published each, less its
window's end). The CPU of one update is then timed offline on the same bag (the worker's
function on the last update's window, process time). Prints a markdown table.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT), str(ROOT / "bench")]

from isolation import bench_env, spread  # noqa: E402


def one_run(seconds: float, tracking: dict, folder: Path, offset: int,
            scenario: str = "identify") -> dict:
    """One realtime run: the plant's late answers and skipped ticks, the safe state, what
    the bag lacks (the report's own checks), and the CPU of the analysis node's worker
    (tracker, governor, margins) over the run, read from /proc while it runs."""
    from fad_analysis.bag.report import recording_problems
    bag = folder / f"run{offset}"  # offsets differ: one per run
    sets = {"duration": seconds, **tracking}
    out = folder / f"run{offset}.out"  # a file, not a pipe the runner could fill
    with out.open("w") as stdout:
        runner = subprocess.Popen(
            [sys.executable, str(ROOT / "launch_fad.py"), "--scenario", scenario, "--mode",
             "realtime", "--json", "--no-analysis", "--bag", str(bag),
             *[arg for k, v in sets.items() for arg in ("--set", f"{k}={v}")]],
            stdout=stdout, stderr=subprocess.DEVNULL, cwd=ROOT, env=bench_env(offset))
        worker_cpu = _watch_worker(runner, seconds + 300)
        if runner.poll() is None:  # past the limit: stopped, by its pid
            runner.kill()
            runner.wait()
            raise SystemExit(f"tracking.py: the runner did not end within {seconds + 300:g} s")
    stdout = out.read_text()
    if not stdout.strip():
        raise SystemExit("tracking.py: the runner gave no summary")
    summary = json.loads(stdout.strip().splitlines()[-1])
    plant = summary.get("health", {}).get("fad_plant", {})
    ticks = int(plant.get("ticks", 0)) or 1
    late = int(plant.get("late_commands", 0)) + int(plant.get("late_hand_positions", 0))
    result = {"late_answers_percent": round(100.0 * late / ticks, 3),
              "skipped_ticks": int(plant.get("skipped_ticks", 0)),
              "safe_state": "error" in summary, "bag": bag,
              "worker_cpu_s": worker_cpu, "run_s": seconds,
              "bag_problems": recording_problems(bag, ended_early="error" in summary)}
    if summary.get("error"):
        result["error"] = summary["error"]
    if tracking and scenario == "identify":
        result.update(updates(bag))
    return result


def _watch_worker(runner: subprocess.Popen, limit: float) -> float | None:
    """The CPU s of the runner's grandchild that is a multiprocessing worker (the analysis
    node's), last read before it ended; None if none was seen. Returns once the runner
    has ended (or after `limit` s)."""
    from fad_runner.capacity import process_cpu_seconds
    seen, deadline = None, time.monotonic() + limit
    while runner.poll() is None and time.monotonic() < deadline:
        for pid in _descendants(runner.pid):
            try:
                if b"spawn_main" in Path(f"/proc/{pid}/cmdline").read_bytes():
                    seen = process_cpu_seconds(pid)  # multiprocessing's spawned worker
            except (OSError, IndexError, ValueError):
                continue  # gone meanwhile
        time.sleep(0.25)
    return seen


def _descendants(pid: int) -> list[int]:
    found, todo = [], [pid]
    while todo:
        parent = todo.pop()
        children = []
        try:  # a child is listed under the thread that started it
            for task in Path(f"/proc/{parent}/task").iterdir():
                children += (task / "children").read_text().split()
        except OSError:
            continue
        found += [int(c) for c in children]
        todo += [int(c) for c in children]
    return found


def updates(bag: Path) -> dict:
    """The updates in the bag: how many, how many identifiable, their latency (s)."""
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore
    from fad_msgs_py.names import OPERATOR_ESTIMATE, OPERATOR_JSON
    latencies, docs = [], []
    with AnyReader([bag], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
        chosen = [c for c in reader.connections if c.topic == OPERATOR_ESTIMATE]
        for connection, log_time, raw in reader.messages(connections=chosen):
            message = reader.deserialize(raw, connection.msgtype)
            stamp = message.header.stamp.sec * 10**9 + message.header.stamp.nanosec
            latencies.append((log_time - stamp) * 1e-9)
            values = {kv.key: kv.value for kv in message.status[0].values}
            docs.append(json.loads(values[OPERATOR_JSON]))
    return {"updates": len(docs), "identifiable": sum(d["identifiable"] for d in docs),
            "latency_s": latencies, "last_tick": docs[-1]["tick"] if docs else None}


def cpu_of_one_update(bag: Path, tick: int) -> float:
    """Process time (s) of the worker's function on the window that ends at `tick`."""
    from fad_analysis.bag.report import read_bag
    from fad_analysis.ros.live import live_track
    from fad_msgs_py.names import FORCE_SENSOR, PLANT_STATE
    from fad_msgs_py.codec import encode_force, encode_plant_state
    from fad_msgs_py.conversions import FORCE_SENSOR_FRAME
    data = read_bag(bag)
    params = data.params
    origin = min(data.stamps[PLANT_STATE])
    force = [encode_force(int(s), float(v), FORCE_SENSOR_FRAME)
             for s, v in zip(data.stamps[FORCE_SENSOR], data.values[FORCE_SENSOR])]
    states = [encode_plant_state(int(s), float(v[0]), 0.0, 0.0)
              for s, v in zip(data.stamps[PLANT_STATE], data.values[PLANT_STATE])]
    start = time.process_time()
    live_track(params, force, states, tick, origin)
    return time.process_time() - start


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=2)
    parser.add_argument("--seconds", type=float, default=40.0)
    parser.add_argument("--every", type=float, default=5.0)
    parser.add_argument("--window", type=float, default=20.0)
    args = parser.parse_args()
    tracking = {"track_every": args.every, "track_window": args.window}
    runs: dict[str, list[dict]] = {"without": [], "with": []}
    with tempfile.TemporaryDirectory() as folder:
        for repeat in range(args.repeats):
            for index, (name, extra) in enumerate((("without", {}), ("with", tracking))):
                run = one_run(args.seconds, extra, Path(folder), 2 * repeat + index)
                runs[name].append(run)
                print(f"{name}: {({k: v for k, v in run.items() if k != 'bag'})}",
                      file=sys.stderr, flush=True)
        last = next((r for r in reversed(runs["with"]) if r.get("last_tick")), None)
        cpu = cpu_of_one_update(last["bag"], last["last_tick"]) if last else None
    print(f"realtime `identify`, {args.seconds:g} s, --bag; tracking: every {args.every:g} s "
          f"over {args.window:g} s\n")
    print("| run | late answers % | skipped ticks | safe state | bag complete | worker CPU, "
          "cores | updates (identifiable) | update latency s |\n|---|---|---|---|---|---|---|---|")
    for name, rows in runs.items():
        counts = "; ".join(f"{r['updates']} ({r['identifiable']})" for r in rows) \
            if name == "with" else "-"
        latency = spread([x for r in rows for x in r.get("latency_s", [])]) \
            if name == "with" else "-"
        worker = spread([r["worker_cpu_s"] / r["run_s"] for r in rows
                         if r["worker_cpu_s"] is not None])
        print(f"| {name} tracking | {spread([r['late_answers_percent'] for r in rows])} "
              f"| {spread([r['skipped_ticks'] for r in rows])} "
              f"| {sum(r['safe_state'] for r in rows)} of {len(rows)} "
              f"| {sum(not r['bag_problems'] for r in rows)} of {len(rows)} | {worker} "
              f"| {counts} | {latency} |")
    print(f"\nCPU of one update, offline on the last record: "
          f"{'n/a' if cpu is None else f'{cpu:.2f} s'}")


if __name__ == "__main__":
    main()
