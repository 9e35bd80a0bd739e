"""fad benchmarks: medians of repeated runs on this machine, written to BENCHMARKS.md.

    python bench/run_all.py [--quick]

Never part of the test suite: timings depend on the machine and its load.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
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
                     f"{folder}/rt"], 60)
        except RuntimeError as exc:  # a safe-state trip or divergence: its bag still tells
            out["realtime run with --bag ended early"] = str(exc).strip().splitlines()[-1]
        report = analyse(f"{folder}/rt")
        for topic, count in report["topics"].items():
            if topic in report["gaps"]:
                out[f"realtime {realtime_seconds:g} s recorded: {topic} messages "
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


def bench_realtime(seconds: float) -> dict:
    env = _env(77)
    runner = subprocess.Popen([sys.executable, str(ROOT / "launch_fad.py"), "--mode", "realtime",
                               "--duration", str(seconds + 6), "--no-analysis"],
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, cwd=ROOT,
                              env=env)
    try:
        probe = subprocess.run([sys.executable, str(ROOT / "bench" / "jitter_probe.py"),
                                str(seconds)], capture_output=True, text=True,
                               timeout=seconds + 90, cwd=ROOT, env=env)
        return json.loads(probe.stdout.strip().splitlines()[-1])
    finally:
        runner.wait(timeout=seconds + 60)


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--quick", action="store_true", help="fewer, shorter runs")
    args = parser.parse_args()
    repeats = 1 if args.quick else 3
    duration = 3.0 if args.quick else 10.0
    analysis = bench_analysis(repeats)
    lockstep = bench_lockstep(repeats, duration)
    reference = bench_reference(duration)
    realtime = bench_realtime(5.0 if args.quick else 20.0)
    recording = bench_recording(repeats, duration, 10.0 if args.quick else 60.0)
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
        "## Realtime mode (rate and period jitter seen by a separate subscriber process)", "",
        "| metric | value |", "|---|---|",
        *[f"| {k} | {v} |" for k, v in realtime.items()], "",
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
