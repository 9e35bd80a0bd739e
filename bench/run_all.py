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
from isolation import bench_env, spread  # noqa: E402


#: the heading mark of sections measured by hand (bench/edge_cases.py, bench/intruder.py):
#: `make bench` keeps them, from the first one on, below what it writes
BY_HAND = "(not made by `make bench`)"


def median_time(fn, repeats: int) -> float:
    samples = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        samples.append(time.perf_counter() - start)
    return statistics.median(samples)


PING_PONG = [("reliable5000", "typed"), ("reliable5000", "raw"), ("reliable100", "raw"),
             ("besteffort1", "raw")]


def bench_ping_pong(repeats: int, seconds: float = 3.0) -> dict[str, list[float]]:
    """Round trips per second of the bare rclpy ping-pong (bench/ping_pong.py)."""
    out = {}
    script = str(ROOT / "bench" / "ping_pong.py")
    for i, (qos, kind) in enumerate(PING_PONG):
        rates = []
        for r in range(repeats):
            env = bench_env(20 + 7 * i + r)
            pong = subprocess.Popen([sys.executable, script, "pong", qos, kind], env=env,
                                    stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
            try:
                ping = subprocess.run([sys.executable, script, "ping", qos, kind,
                                       str(seconds)], capture_output=True, text=True,
                                      timeout=60, env=env)
                rates.append(json.loads(ping.stdout.strip().splitlines()[-1])
                             ["round_trips_per_s"])
            finally:
                pong.send_signal(signal.SIGINT)
                pong.wait(timeout=30)
        out[f"{qos}, {kind}"] = rates
    return out


def bench_analysis(repeats: int) -> dict:
    from fad_analysis.theory.equal_delay import critical_delays, equal_delay
    from fad_analysis.theory.independent import stability_chart
    from fad_analysis.theory.sampled import sampled_stability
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


def _launch(args, offset) -> dict:
    out = subprocess.run([sys.executable, str(ROOT / "launch_fad.py"), "--json",
                          "--no-analysis", *args], capture_output=True, text=True,
                         timeout=600, cwd=ROOT, env=bench_env(offset))
    if out.returncode != 0:
        raise RuntimeError(out.stderr)
    return json.loads(out.stdout.strip().splitlines()[-1])


def bench_lockstep(repeats: int, duration: float) -> dict[str, list[dict]]:
    """The `paper` lift in lockstep: each configuration's runner summaries."""
    import tempfile
    configs = {
        "separate processes, EventsExecutor": [],
        "separate processes, --bag": ["--bag", "BAG"],
        "--compose, EventsExecutor": ["--compose"],
        "separate processes, SingleThreadedExecutor": ["--single-threaded-executor"],
    }
    results = {}
    with tempfile.TemporaryDirectory() as folder:
        for i, (name, extra) in enumerate(configs.items()):
            runs = []
            for r in range(repeats):
                args = [a.replace("BAG", f"{folder}/bag{i}_{r}") for a in extra]
                runs.append(_launch(["--duration", str(duration), *args], 10 * i + r))
            results[name] = runs
    return results


def cpu_per_tick(repeats: int, short: float, long: float) -> dict[str, list[float]]:
    """CPU us per tick of each node and the runner's observer: the CPU time of a long
    lockstep run less a short one's (start-up and teardown cancel), over the ticks between."""
    out: dict[str, list[float]] = {}
    for r in range(repeats):
        a = _launch(["--duration", str(short)], 30 + r)["cpu_seconds"]
        b = _launch(["--duration", str(long)], 40 + r)["cpu_seconds"]
        for name in b:
            out.setdefault(name, []).append(
                round((b[name] - a[name]) / ((long - short) * 1000) * 1e6, 1))
    return out


def bench_memory(duration: float) -> dict:
    """Peak resident memory of each node (the runner reads VmHWM while they run)."""
    import tempfile
    with tempfile.TemporaryDirectory() as folder:
        return _launch(["--duration", str(duration), "--bag", f"{folder}/m"], 70)["peak_rss_mib"]


def bench_play(repeats: int, duration: float) -> dict[str, list[dict]]:
    """`fad-analysis play` of a lockstep `paper` bag (5 topics at 1 kHz) at --rate 1 and 2,
    nobody listening: its pace and how late each message went out against the bag."""
    import tempfile
    out: dict[str, list[dict]] = {}
    with tempfile.TemporaryDirectory() as folder:
        _launch(["--duration", str(duration), "--bag", f"{folder}/p"], 90)
        for rate in ("1", "2"):
            runs = []
            for r in range(repeats):
                played = subprocess.run(
                    [sys.executable, "-m", "fad_analysis.cli", "play", f"{folder}/p",
                     "--rate", rate, "--json"], capture_output=True, text=True, timeout=600,
                    cwd=ROOT, env=bench_env(91 + r))
                if played.returncode != 0:
                    raise RuntimeError(played.stderr)
                runs.append(json.loads(played.stdout))
            out[rate] = runs
    return out


def _play_rows(play: dict[str, list[dict]]) -> list[str]:
    rows = ["| --rate | wall s per log s (ideal 1/rate) | late p50 (us) | late p99 (us) | "
            "late max (us) |", "|---|---|---|---|---|"]
    for rate, runs in play.items():
        rows.append(f"| {rate} | {spread([r['seconds'] / r['log_span_seconds'] for r in runs])} | "
                    + " | ".join(f"{spread([r['lateness_us'][k] for r in runs])}"
                                 for k in ("p50", "p99", "max")) + " |")
    return rows


def bench_reference(duration: float) -> float:
    from fad_analysis.theory.scheme import run_scheme
    return median_time(lambda: run_scheme({**defaults(), "duration": duration}), 3)


def bench_realtime(seconds: float, extra: list[str], offset: int, share: float = 0.0) -> dict:
    """A realtime run recorded with --bag and watched by the runner's observer and by a
    separate subscriber (bench/jitter_probe.py); `share`: with bench/cpu_thief.py taking
    that share of every millisecond on each core."""
    import tempfile
    from cpu_thief import thief
    env = bench_env(offset)
    with thief(share):
        with tempfile.TemporaryDirectory() as folder:
            runner = subprocess.Popen(
                [sys.executable, str(ROOT / "launch_fad.py"), "--mode", "realtime",
                 "--duration", str(seconds + 6), "--no-analysis", "--json", "--bag",
                 f"{folder}/rt", *extra], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                text=True, cwd=ROOT, env=env)
            try:
                probe = subprocess.run([sys.executable, str(ROOT / "bench" / "jitter_probe.py"),
                                        str(seconds)], capture_output=True, text=True,
                                       timeout=seconds + 90, cwd=ROOT, env=env)
                result = json.loads(probe.stdout.strip().splitlines()[-1])
            finally:
                out, _ = runner.communicate(timeout=seconds + 60)
            from fad_analysis.bag.report import read_bag, recording_problems
            from fad_analysis.ros.observer import RECORDED
            # read once, not analysed: the whole report of a 60 s bag took minutes
            bag = read_bag(f"{folder}/rt")
            counts = [n for topic, n in bag.counts.items() if topic in RECORDED]
            result["bag_messages_per_topic_min_max"] = f"{min(counts)}-{max(counts)}"
            summary = json.loads(out.strip().splitlines()[-1])
            # the report's own checks: every expected sample of every topic is in the bag
            result["bag_problems"] = len(recording_problems(
                f"{folder}/rt", ended_early="error" in summary, data=bag))
    capacity = summary.get("capacity", {})  # the runner's first-second check
    result["capacity_share"] = capacity.get("share")
    plant = summary.get("health", {}).get("fad_plant", {})
    ticks = int(plant.get("ticks", 0)) or 1
    late = int(plant.get("late_commands", 0)) + int(plant.get("late_hand_positions", 0))
    result.update({"run": summary.get("error", "completed"),
                   "late_answers_percent": round(100.0 * late / ticks, 3)})
    # None where the plant's last report had none: `spread` counts only the runs that had
    # one (a nan poisoned the median, min and max of all five on 2026-12-21)
    for q in ("p99", "max"):
        value = plant.get(f"tick_lateness_{q}_us")
        result[f"plant_tick_lateness_{q}_us"] = None if value is None else float(value)
    result.update({"skipped_ticks": int(plant.get("skipped_ticks", 0)),
                   "safe_state": plant.get("safe_state")})
    return result


def _start_realtime_series(seconds: float, folder: str, offset: int, host=None,
                           external=()) -> tuple[subprocess.Popen, dict]:
    """A realtime run that saves --series to FOLDER/series.npz; `host`: in that namespace."""
    command = [sys.executable, str(ROOT / "launch_fad.py"), "--json", "--no-analysis",
               "--mode", "realtime", "--duration", str(seconds),
               "--series", f"{folder}/series.npz", "--logs", f"{folder}/logs",
               "--set", "stale_timeout=0.5",
               *[arg for role in external for arg in ("--external", role)]]
    env = bench_env(offset)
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


PROFILED = (("plant", "fad_plant_sim.node"), ("human", "fad_human_model.node"),
            ("controller", "fad_control.node"))


def _profile_children(command: list[str], marks: dict[str, str], seconds: float, offset: int,
                      folder: str, kind: str, gil: bool = False,
                      fifo: int = 0) -> dict[str, Path]:
    """py-spy records, all at once, of the children of `command` whose command line holds
    each role's mark; {role: raw file}."""
    from pyspy_profile import record_command
    sys.path.insert(0, str(ROOT / "tests"))
    from graph_support import child_pid
    parent = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                              cwd=ROOT, env=bench_env(offset))
    try:
        pids = {role: child_pid(parent, mark) for role, mark in marks.items()}
        time.sleep(4.0)  # past start-up and discovery
        recorders = [subprocess.Popen(record_command(pid, seconds,
                                                     Path(folder) / f"{kind}_{role}.raw",
                                                     gil=gil, fifo=fifo),
                                      stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
                     for role, pid in pids.items()]
        for process in recorders:
            process.wait(timeout=seconds + 90)
    finally:
        parent.send_signal(signal.SIGINT)
        try:
            parent.wait(timeout=60)
        except subprocess.TimeoutExpired:
            parent.kill()
            parent.wait()
    return {role: Path(f"{folder}/{kind}_{role}.raw") for role in marks}


def bench_profile(seconds: float, mode: str = "lockstep") -> dict:
    """py-spy samples of the loop nodes in a run of `mode`, and of their bare counterparts
    in the floor probe's (bench/floor.py), recorded at once per kind: where the time goes,
    by function (the graph's) and by category (both). Lockstep compares GIL-holding shares
    (the rates differ); realtime, where graph and floor both tick at 1 kHz, on-CPU samples
    as us per tick."""
    import shutil
    import tempfile
    from pyspy_profile import categories, top
    if shutil.which("py-spy") is None:
        return {"not measured": "py-spy is not installed (make bench installs it)"}
    out: dict = {"functions": {}, "categories": {}, "seconds": seconds, "mode": mode}
    fifo = defaults()["realtime_priority"] if mode == "realtime" else 0
    graph_command = [sys.executable, str(ROOT / "launch_fad.py"), "--no-analysis",
                     "--mode", mode, "--duration", "600"]
    floor_command = [sys.executable, str(ROOT / "bench" / "floor.py"), "run", mode,
                     "2000000" if mode == "lockstep" else "600000", "--readers", "1",
                     "--fifo", str(fifo)]
    held = mode == "lockstep"  # the kind the categories are taken from
    with tempfile.TemporaryDirectory() as folder:
        sampler = fifo + 1 if fifo else 0
        graph = _profile_children(graph_command, dict(PROFILED), seconds, 90, folder, "graph",
                                  fifo=sampler)
        graph_held = (_profile_children(graph_command, dict(PROFILED), seconds, 91, folder,
                                        "gil", gil=True) if held else graph)
        floor = _profile_children(floor_command, {role: role for role, _ in PROFILED},
                                  seconds, 92, folder, "floor", gil=held, fifo=sampler)
        for role, _ in PROFILED:
            out["functions"][role] = top(graph[role], 8)
            out["categories"][role] = {"graph": categories(graph_held[role]),
                                       "floor": categories(floor[role])}
    return out


def _profile_rows(profile: dict) -> list[str]:
    """By category, the graph's node beside the floor's, then the graph's top functions."""
    if "not measured" in profile:
        return ["## Profile (py-spy)", "", profile["not measured"]]
    from pyspy_profile import CATEGORIES, RATE
    wall = profile["seconds"] * RATE
    realtime = profile.get("mode") == "realtime"
    # realtime: a sample is 1/RATE s of a thread on CPU, over seconds * 1000 ticks
    per_tick = 1e6 / (RATE * profile["seconds"] * 1000)
    rows = [f"## Profile (py-spy, {profile.get('mode', 'lockstep')}; the graph's loop nodes "
            "and their bare counterparts in bench/floor.py, each kind recorded at once)", ""]
    if realtime:
        rows += [f"On-CPU samples of the Python threads over {profile['seconds']:g} s, both "
                 "at 1000 ticks/s, as us per tick: all, and by category (in rclpy's "
                 "`Publisher.publish`; in the callbacks' Python, the node's or the probe's; "
                 "in the executor's own loop; in the tick thread's loop, its sleep and "
                 "wake-up), floor / graph. py-spy (in SCHED_FIFO above the nodes) counts a "
                 "thread runnable when sampled, preempted ones included, so these read "
                 "above /proc's CPU figures: compare floor with graph, not with other "
                 "tables. Fast DDS's own threads are not Python's and not sampled.", ""]
    else:
        rows += [f"Samples of a thread holding the GIL (`--gil`) over {profile['seconds']:g}"
                 " s: their share of the wall time, and by category (in rclpy's "
                 "`Publisher.publish`; in the callbacks' Python, the node's or the probe's; "
                 "in the executor's own loop), floor / graph. The tick rates differ: compare "
                 "per tick with the CPU table above.", ""]
    rows += ["| node | " + ("us per tick" if realtime else "GIL held") + " | "
             + " | ".join(CATEGORIES) + " |", "|---|---|" + "---|" * len(CATEGORIES)]
    for role, kinds in profile["categories"].items():
        floor, graph = kinds["floor"], kinds["graph"]
        if realtime:
            cells = [f"{floor['samples'] * per_tick:.0f} / {graph['samples'] * per_tick:.0f}"]
            cells += [f"{floor[n] * floor['samples'] * per_tick:.0f} / "
                      f"{graph[n] * graph['samples'] * per_tick:.0f}" for n in CATEGORIES]
        else:
            cells = [f"{floor['samples'] / wall:.0%} / {graph['samples'] / wall:.0%}"]
            cells += [f"{floor[n]:.0%} / {graph[n]:.0%}" for n in CATEGORIES]
        rows.append(f"| {role} | " + " | ".join(cells) + " |")
    rows += ["", "On-CPU samples per function of the graph's nodes (without `--gil`):", "",
             "| node | function | self | inclusive |", "|---|---|---|---|"]
    rows += [f"| {role} | {name} | {own:.1%} | {incl:.1%} |"
             for role, top in profile["functions"].items() for name, own, incl in top]
    return rows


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


def _realtime_rows(runs: dict[str, list[dict]]) -> list[str]:
    names = list(runs)
    keys = [k for k in next(iter(runs.values()))[0] if k != "window_s"]
    rows = ["| metric | " + " | ".join(names) + " |", "|---|" + "---|" * len(names)]
    for key in keys:
        cells = []
        for name in names:
            values = [r[key] for r in runs[name]]
            numeric = all(isinstance(v, (int, float)) for v in values)
            cells.append(spread(values) if numeric else "; ".join(sorted(set(map(str, values)))))
        rows.append(f"| {key} | " + " | ".join(cells) + " |")
    return rows


THIEF_SHARES = (0.0, 0.4, 0.5)  # bench/cpu_thief.py: the machine as is, 1/0.6 and 2x slower


def _realtime_name(share: float) -> str:
    return "no thief" if not share else f"thief s = {share:g}"


def bench_realtime_thief(repeats: int, seconds: float) -> dict[str, list[dict]]:
    """Realtime `paper --bag` with the CPU thief at each share, interleaved."""
    runs: dict[str, list[dict]] = {_realtime_name(s): [] for s in THIEF_SHARES}
    for r in range(repeats):
        for i, share in enumerate(THIEF_SHARES):
            runs[_realtime_name(share)].append(
                bench_realtime(seconds, [], 77 + 5 * r + i, share))
    return runs


def floor_sections(repeats: int) -> list[str]:
    """The graph against its topology's floor (bench/against_floor.py), in both modes and
    with --bag: Markdown lines."""
    from against_floor import compare, rows
    lines = []
    for mode, bag in (("lockstep", False), ("realtime", False), ("realtime", True)):
        lines += [f"### {mode}{', --bag (the floor with a second reader)' if bag else ''}", "",
                  *rows(compare(mode, repeats, bag), mode), ""]
    return lines


def floor_heading() -> list[str]:
    return ["## The graph against its topology's floor (bench/against_floor.py, bench/floor.py)",
            "", "CPU per tick: a 12 s run less a 2 s run of the same kind, per process; the "
            "floor is the bare probe of the graph's topology (same topics, types, QoS, "
            "EventsExecutor, pipelining; raw bytes, no physics), its readers in the places of "
            "the runner's observer (`fad_observer`) and the recorder (`fad_analysis`). Each "
            "repeat runs the floor, then the graph; the ratio is taken within a repeat.", ""]


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--quick", action="store_true", help="fewer, shorter runs")
    parser.add_argument("--only", choices=("floor", "realtime", "profile"),
                        help="one section, written to BENCHMARKS.md as measured by hand")
    args = parser.parse_args()
    repeats = 1 if args.quick else 5
    duration = 3.0 if args.quick else 10.0
    realtime_seconds = 10.0 if args.quick else 60.0
    if args.only:
        write_by_hand(only_section(args.only, repeats, realtime_seconds))
        return
    analysis = bench_analysis(repeats)
    ping = bench_ping_pong(repeats)
    lockstep = bench_lockstep(repeats, duration)
    ping_after = bench_ping_pong(repeats)  # the machine may have changed meanwhile
    cpu = cpu_per_tick(1 if args.quick else 3, 2.0, duration)
    reference = bench_reference(duration)
    floor = floor_sections(repeats)
    realtime = bench_realtime_thief(repeats, realtime_seconds)
    hops = bench_hops(5.0 if args.quick else 20.0)
    profile = bench_profile(3.0 if args.quick else 8.0)
    profile_realtime = bench_profile(3.0 if args.quick else 8.0, "realtime")
    memory = bench_memory(duration)
    play = bench_play(repeats, duration)
    typed = statistics.median(ping["reliable5000, typed"] + ping_after["reliable5000, typed"])
    factors = {name: [run["real_time_factor"] for run in runs] for name, runs in lockstep.items()}
    lines = [
        "# Benchmarks", "",
        f"Machine: {platform.node()}, {platform.processor() or platform.machine()}, "
        f"{os.cpu_count()} cores, Python {platform.python_version()}; "
        f"{time.strftime('%Y-%m-%d %H:%M')}. Made by `make bench` (bench/run_all.py). Each "
        f"figure is the median of {repeats} run(s), with (min-max, n).", "",
        "## Baseline: bare rclpy ping-pong, two processes, EventsExecutor (bench/ping_pong.py)",
        "", "| QoS, messages | round trips/s before the graph runs | after |", "|---|---|---|",
        *[f"| {k} | {spread(v)} | {spread(ping_after[k])} |" for k, v in ping.items()], "",
        "## Analysis (one process)", "", "| what | median |", "|---|---|",
        *[f"| {k} | {v:.4g} |" for k, v in analysis.items()], "",
        f"## Lockstep, `paper` scenario, {duration:g} s at 1 kHz (real-time factor = "
        "simulated / wall time from first to last tick, the runner's observer taking all four "
        "data topics)", "",
        "| configuration | real-time factor | ticks/s over typed ping-pong round trips/s |",
        "|---|---|---|",
        *[f"| {k} | {spread(v)} | {statistics.median(v) * 1000 / typed:.2f} |"
          for k, v in factors.items()], "",
        f"Typed reliable ping-pong of the same run: {typed:.0f} round trips/s (median of "
        f"before and after). Single-process reference (the same models, "
        f"`fad_analysis.theory.scheme.run_scheme`): {duration:g} s simulated in "
        f"{reference:.3f} s, "
        f"real-time factor {duration / reference:.1f}.", "",
        f"## CPU time per tick (lockstep; a {duration:g} s run less a 2 s run, over the ticks "
        "between; from /proc)", "", "| process | us per tick |", "|---|---|",
        *[f"| {k} | {spread(v)} |" for k, v in cpu.items()], "",
        *floor_heading(), *floor, *realtime_heading(realtime_seconds),
        *_realtime_rows(realtime), "",
        "## Per-hop latency in realtime (nominal tick time to receipt by the runner, same "
        "clock)", "", *_hop_rows(hops), "",
        *_profile_rows(profile), "", *_profile_rows(profile_realtime), "",
        f"## Memory: peak resident set per node (lockstep, {duration:g} s, `--bag`)", "",
        "| node | peak RSS (MiB) |", "|---|---|",
        *[f"| {k} | {v:g} |" for k, v in memory.items()], "",
        f"## Replay: `fad-analysis play` of a {duration:g} s lockstep bag (five 1 kHz topics, "
        "nobody listening; lateness = publish time against the bag's log time / rate)", "",
        *_play_rows(play), "",
    ]
    target = ROOT / "BENCHMARKS.md"
    _, kept = _split(target)
    target.write_text("\n".join(lines) + ("\n" + kept if kept else ""))  # keep hand-made
    print("\n".join(lines))


def realtime_heading(seconds: float) -> list[str]:
    return [f"## Realtime, {seconds:g} s, `paper`, `--bag`, default `stale_timeout`, "
            "pipelined, with and without bench/cpu_thief.py (seen by a separate subscriber; "
            "the plant's own health; runs interleaved)", ""]


def only_section(name: str, repeats: int, realtime_seconds: float) -> list[str]:
    if name == "floor":
        lines = floor_heading() + floor_sections(repeats)
    elif name == "profile":
        lines = _profile_rows(bench_profile(8.0, "realtime")) + [""]
        repeats = 1
    else:
        lines = realtime_heading(realtime_seconds) + _realtime_rows(
            bench_realtime_thief(repeats, realtime_seconds)) + [""]
    lines[0] += f" {BY_HAND}"
    return [*lines[:1], "", f"`python bench/run_all.py --only {name}`, "
            f"{time.strftime('%Y-%m-%d %H:%M')}, {repeats} repeat(s).", *lines[1:]]


def _split(target: Path) -> tuple[str, str]:
    """(what `make bench` made, the sections measured by hand from the first one on)."""
    text = target.read_text() if target.exists() else ""
    by_hand = text.find(BY_HAND) if BY_HAND in text else len(text)
    start = text.rfind("\n## ", 0, by_hand) + 1 if by_hand < len(text) else len(text)
    return text[:start], text[start:]


def write_by_hand(lines: list[str]) -> None:
    """A section measured on its own, first among the hand-made ones."""
    target = ROOT / "BENCHMARKS.md"
    made, kept = _split(target)
    target.write_text(made + "\n".join(lines) + "\n" + kept)
    print("\n".join(lines))


if __name__ == "__main__":
    main()
