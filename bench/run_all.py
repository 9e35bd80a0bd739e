"""fad benchmarks: medians of repeated runs on this machine, written to BENCHMARKS.md.

    python bench/run_all.py [--quick]

Never part of the test suite: timings depend on the machine and its load.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import signal
import statistics
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from fad_msgs_py.params import defaults  # noqa: E402


def median_time(fn, repeats: int) -> float:
    samples = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        samples.append(time.perf_counter() - start)
    return statistics.median(samples)


def bench_analysis(repeats: int) -> dict:
    from fad_analysis.equal_delay import critical_delays, equal_delay
    from fad_analysis.independent import stability_chart
    from fad_analysis.sampled import sampled_stability
    import numpy as np
    p = defaults()
    gains = np.linspace(50, 200, 151)
    return {
        "critical delay, one parameter set (ms)":
            1e3 * median_time(lambda: equal_delay(p), 50 * repeats),
        "K_A sweep, 151 points, d_c + d1_c + d2_c (s)":
            median_time(lambda: [critical_delays({**p, "KA": g}) for g in gains], repeats),
        "stability chart 100 x 100 (s)":
            median_time(lambda: stability_chart(p, 0.8, 0.45, 100, 100), repeats),
        "sampled-data eigenvalues at 1 kHz, d = 40 ms (ms)":
            1e3 * median_time(lambda: sampled_stability(p, 1000.0, 0.04, 0.04), 20 * repeats),
    }


def _env(offset: int) -> dict:
    env = dict(os.environ)
    env["ROS_DOMAIN_ID"] = str((os.getpid() + offset) % 100 + 1)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env["PYTHONPATH"] = str(ROOT)
    return env


def _launch(args, offset) -> dict:
    out = subprocess.run([sys.executable, str(ROOT / "launch_fad.py"), "--json",
                          "--no-analysis", *args], capture_output=True, text=True,
                         timeout=600, cwd=ROOT, env=_env(offset))
    if out.returncode != 0:
        raise RuntimeError(out.stderr)
    return json.loads(out.stdout.strip().splitlines()[-1])


def bench_lockstep(repeats: int, duration: float) -> dict:
    configs = {
        "separate processes, EventsExecutor": [],
        "separate processes, SingleThreadedExecutor": ["--single-threaded-executor"],
        "--compose, EventsExecutor": ["--compose"],
        "--compose, SingleThreadedExecutor": ["--compose", "--single-threaded-executor"],
    }
    results = {}
    for i, (name, extra) in enumerate(configs.items()):
        factors = [_launch(["--duration", str(duration), *extra], 10 * i + r)["real_time_factor"]
                   for r in range(repeats)]
        results[name] = statistics.median(factors)
    return results


def bench_recording(repeats: int, duration: float, realtime_seconds: float) -> dict:
    """The analysis node's cost: lockstep speed with --bag, and drops in a realtime bag."""
    import tempfile
    from fad_analysis.bag_report import analyse
    out = {}
    with tempfile.TemporaryDirectory() as folder:
        factors = [_launch(["--duration", str(duration), "--bag", f"{folder}/l{r}"], 50 + r)
                   ["real_time_factor"] for r in range(repeats)]
        out["lockstep real-time factor with --bag (separate processes)"] = \
            statistics.median(factors)
        try:
            _launch(["--mode", "realtime", "--duration", str(realtime_seconds), "--bag",
                     f"{folder}/rt", "--set", "stale_timeout=0.5"], 60)
        except RuntimeError as exc:  # a safe-state trip or divergence: its bag still tells
            out["realtime run with --bag ended early"] = str(exc).strip().splitlines()[-1]
        report = analyse(f"{folder}/rt")
        for topic, count in report["topics"].items():
            if topic in report["gaps"]:
                out[f"realtime {realtime_seconds:g} s (stale_timeout 0.5 s) recorded: {topic} "
                    f"messages "
                    f"(expected about {1000 * realtime_seconds:.0f}), late ticks"] = \
                    f"{count}, {report['gaps'][topic]['late_ticks']}"
    return out


def bench_memory(duration: float) -> dict:
    """Peak resident memory of each node (the runner reads VmHWM while they run)."""
    import tempfile
    with tempfile.TemporaryDirectory() as folder:
        return _launch(["--duration", str(duration), "--bag", f"{folder}/m"], 70)["peak_rss_mib"]


def bench_reference(duration: float) -> float:
    from fad_analysis.scheme import run_scheme
    return median_time(lambda: run_scheme({**defaults(), "duration": duration}), 3)


def bench_realtime(seconds: float, extra: list[str], offset: int) -> dict:
    """Rate, period jitter and latency of the force sensor seen by a separate process, and
    how the run ended (a stale input trips the safe state and ends it early)."""
    env = _env(offset)
    runner = subprocess.Popen([sys.executable, str(ROOT / "launch_fad.py"), "--mode", "realtime",
                               "--duration", str(seconds + 6), "--no-analysis", "--json",
                               *extra], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                              text=True, cwd=ROOT, env=env)
    try:
        probe = subprocess.run([sys.executable, str(ROOT / "bench" / "jitter_probe.py"),
                                str(seconds)], capture_output=True, text=True,
                               timeout=seconds + 90, cwd=ROOT, env=env)
        result = json.loads(probe.stdout.strip().splitlines()[-1])
    finally:
        out, _ = runner.communicate(timeout=seconds + 60)
    summary = json.loads(out.strip().splitlines()[-1])
    plant = summary.get("health", {}).get("fad_plant", {})
    result["run"] = summary.get("error", "completed")
    result["late commands, hand positions"] = \
        f"{plant.get('late_commands')}, {plant.get('late_hand_positions')}"
    return result


def _start_realtime_series(seconds: float, folder: str, offset: int, host=None,
                           external=()) -> tuple[subprocess.Popen, dict]:
    """A realtime run that saves --series to FOLDER/series.npz; `host`: in that namespace."""
    command = [sys.executable, str(ROOT / "launch_fad.py"), "--json", "--no-analysis",
               "--mode", "realtime", "--duration", str(seconds),
               "--series", f"{folder}/series.npz", "--logs", f"{folder}/logs",
               "--set", "stale_timeout=0.5",
               *[arg for role in external for arg in ("--external", role)]]
    env = _env(offset)
    if host is not None:
        command, env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = host.command(*command), "SUBNET"
    return subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, cwd=ROOT, env=env), env


def _finish_realtime_series(runner: subprocess.Popen, folder: str, seconds: float):
    """(hop latencies, the plant's last health values) of a run started as above."""
    import numpy as np
    from hops import hop_latencies
    out = runner.communicate(timeout=seconds + 120)[0]
    summary = json.loads(out.strip().splitlines()[-1])
    series = dict(np.load(f"{folder}/series.npz"))
    return hop_latencies(series), summary.get("health", {}).get("fad_plant")


def bench_hops(seconds: float) -> dict:
    """Per-hop latency in realtime: all nodes on this host, then the human on another."""
    import tempfile
    sys.path.insert(0, str(ROOT / "tests"))
    import netns
    out = {}
    with tempfile.TemporaryDirectory() as folder:
        runner, _ = _start_realtime_series(seconds, folder, 80)
        out["one host"] = _finish_realtime_series(runner, folder, seconds)
    if netns.available():
        out["two hosts"] = f"not measured: {netns.available()}"
        return out
    with tempfile.TemporaryDirectory() as folder, netns.VethPair() as link:
        runner, env = _start_realtime_series(seconds, folder, 81, link.b, ["human"])
        human = link.a.start_node("fad_human_model.node",
                                  Path(folder) / "logs" / "fad_params.yaml",
                                  stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                                  cwd=ROOT, env=env)
        try:
            out["two hosts (human across a veth link)"] = _finish_realtime_series(
                runner, folder, seconds)
        finally:
            human.send_signal(signal.SIGINT)
            human.wait(timeout=30)
    return out


def bench_profile(seconds: float) -> dict:
    """py-spy samples of the plant and the human in a lockstep run: where the time goes."""
    import shutil
    import tempfile
    from pyspy_profile import record, top
    sys.path.insert(0, str(ROOT / "tests"))
    from graph_support import child_pid
    if shutil.which("py-spy") is None:
        return {"not measured": "py-spy is not installed (make bench installs it)"}
    out = {}
    env = _env(90)
    runner = subprocess.Popen([sys.executable, str(ROOT / "launch_fad.py"), "--no-analysis",
                               "--duration", "600"], stdout=subprocess.DEVNULL,
                              stderr=subprocess.DEVNULL, cwd=ROOT, env=env)
    try:
        with tempfile.TemporaryDirectory() as folder:
            for role, module in (("plant", "fad_plant_sim.node"),
                                 ("human", "fad_human_model.node")):
                pid = child_pid(runner, module)
                time.sleep(2.0)  # past start-up
                out[role] = top(record(pid, seconds, Path(folder) / f"{role}.raw"), 8)
    finally:
        runner.send_signal(signal.SIGINT)
        runner.wait(timeout=60)
    return out


def _hop_rows(hops: dict) -> list[str]:
    rows = ["| where | hop | p50 (us) | p99 (us) | max (us) |", "|---|---|---|---|---|"]
    pacing = []
    for where, value in hops.items():
        if isinstance(value, str):
            rows.append(f"| {where} | {value} | | | |")
            continue
        latencies, health = value
        for hop, stats in latencies.items():
            rows.append(f"| {where} | {hop} | {stats['p50_us']} | {stats['p99_us']} | "
                        f"{stats['max_us']} |")
        if health:
            pacing.append(f"{where}: the plant waited at {health.get('waited_ticks')} ticks; "
                          f"late: {health.get('late_commands')} commands, "
                          f"{health.get('late_hand_positions')} hand positions.")
    return rows + [""] + pacing


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--quick", action="store_true", help="fewer, shorter runs")
    args = parser.parse_args()
    repeats = 1 if args.quick else 3
    duration = 3.0 if args.quick else 10.0
    analysis = bench_analysis(repeats)
    lockstep = bench_lockstep(repeats, duration)
    reference = bench_reference(duration)
    realtime_seconds = 10.0 if args.quick else 60.0
    relaxed = ["--set", "stale_timeout=0.5"]  # a scheduling gap here is not a fault
    realtime = {
        "paced, stale_timeout 0.5 s": bench_realtime(realtime_seconds, relaxed, 77),
        "unpaced (answer_wait=0), stale_timeout 0.5 s":
            bench_realtime(realtime_seconds, [*relaxed, "--set", "answer_wait=0"], 78),
        "paced, default stale_timeout 20 ms": bench_realtime(realtime_seconds, [], 79)}
    hops = bench_hops(5.0 if args.quick else 20.0)
    profile = bench_profile(3.0 if args.quick else 8.0)
    recording = bench_recording(repeats, duration, realtime_seconds)
    memory = bench_memory(duration)
    best = max(lockstep.values())
    lines = [
        "# Benchmarks", "",
        f"Machine: {platform.node()}, {platform.processor() or platform.machine()}, "
        f"{os.cpu_count()} cores, Python {platform.python_version()}; "
        f"{time.strftime('%Y-%m-%d %H:%M')}. Made by `make bench` (bench/run_all.py): "
        f"medians of {repeats} run(s).", "",
        "## Analysis (one process)", "", "| what | median |", "|---|---|",
        *[f"| {k} | {v:.4g} |" for k, v in analysis.items()], "",
        f"## Lockstep graph, {duration:g} s at 1 kHz (real-time factor = simulated / wall time "
        "from first to last tick, runner's observer recording all four data topics)", "",
        "| configuration | real-time factor |", "|---|---|",
        *[f"| {k} | {v:.3f} |" for k, v in lockstep.items()], "",
        f"Single-process reference (the same models, `fad_analysis.scheme.run_scheme`): "
        f"{duration:g} s simulated in {reference:.3f} s, real-time factor "
        f"{duration / reference:.1f}; the fastest graph is "
        f"{(duration / reference) / best:.1f}x slower (the cost of distribution).", "",
        f"## Realtime mode, {realtime_seconds:g} s (the force sensor seen by a separate "
        "subscriber process; paced and unpaced side by side in one run)", "",
        "| metric | " + " | ".join(realtime) + " |", "|---|" + "---|" * len(realtime),
        *[f"| {k} | " + " | ".join(str(r.get(k)) for r in realtime.values()) + " |"
          for k in next(iter(realtime.values()))], "",
        "## Per-hop latency in realtime (stamp at the plant's tick to receipt by the runner, "
        "same clock)", "", *_hop_rows(hops), "",
        "## Profile (py-spy, lockstep run, on-CPU samples per function)", "",
        "| node | function | self | inclusive |", "|---|---|---|---|",
        *[f"| {role} | {name} | {own:.1%} | {incl:.1%} |" for role, rows in profile.items()
          if isinstance(rows, list) for name, own, incl in rows],
        *[f"{role}: {rows}" for role, rows in profile.items() if isinstance(rows, str)], "",
        "## Recording (the analysis node, `--bag`)", "", "| metric | value |", "|---|---|",
        *[f"| {k} | {v} |" for k, v in recording.items()], "",
        f"## Memory: peak resident set per node (lockstep, {duration:g} s, `--bag`)", "",
        "| node | peak RSS (MiB) |", "|---|---|",
        *[f"| {k} | {v:g} |" for k, v in memory.items()], "",
    ]
    (ROOT / "BENCHMARKS.md").write_text("\n".join(lines))
    print("\n".join(lines))


if __name__ == "__main__":
    main()
