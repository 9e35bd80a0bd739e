"""A realtime graph left running: nothing injected, everything counted (issue 31, part 2).

    python bench/soak.py [--minutes M] [--sample S] [--scenario NAME] [--json]

Runs realtime NAME (`paper`) with `--bag` for M minutes and, every S seconds, reads each
of the runner's processes from /proc: resident set, file descriptors, threads, CPU time
and the datagrams its UDP sockets dropped (a full receive buffer); and the /dev/shm files
(Fast DDS's shared-memory ports and their locks). At the end:
the runner's summary (skipped ticks, late answers, safe state), the bag by the report's
own checks (every message there, or what it lacks), and for each process the growth of its
resident set (and its trend, a line fitted), its descriptors and threads from the first
minute (SETTLE) to the last sample with the whole graph running, and its CPU per second
over the first and the last fifth of the run (12 minutes each of an hour). Prints a
markdown table, or JSON.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT), str(ROOT / "bench")]

from isolation import bench_env  # noqa: E402

from fad_runner.capacity import process_cpu_seconds, process_status  # noqa: E402

SETTLE = 60.0  # s: the resident set's growth is counted from here (imports, first bags)


def children(pid: int) -> dict[str, int]:
    """{role: pid} of the runner `pid` and its node processes (by their module)."""
    found = {"runner": pid}
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            fields = Path(f"/proc/{entry}/stat").read_text().rsplit(")", 1)[1].split()
            if int(fields[1]) != pid:
                continue
            words = Path(f"/proc/{entry}/cmdline").read_bytes().split(b"\0")
        except OSError:
            continue
        module = next((w.decode() for w in words if w.startswith(b"fad_")), f"pid {entry}")
        found[module.removesuffix(".node").split(".")[0]] = int(entry)
    return found


def udp_drops() -> dict[str, int]:
    """{socket inode: datagrams dropped so far} of every UDP socket (/proc/net/udp)."""
    drops = {}
    for table in ("/proc/net/udp", "/proc/net/udp6"):
        for line in Path(table).read_text().splitlines()[1:]:
            fields = line.split()
            drops[fields[9]] = int(fields[-1])
    return drops


def _link(path: str) -> str:
    try:
        return os.readlink(path)
    except OSError:  # closed since it was listed
        return ""


def reading(pid: int, drops: dict[str, int]) -> dict | None:
    """Resident set (KiB), its peak, descriptors, threads, CPU (s) of `pid`, and what its
    UDP sockets dropped (`drops`: udp_drops())."""
    try:
        status = process_status(pid)
        fds = os.listdir(f"/proc/{pid}/fd")
        links = [_link(f"/proc/{pid}/fd/{fd}") for fd in fds]
        return {"rss_kib": status["VmRSS"], "hwm_kib": status["VmHWM"],
                "threads": status["Threads"], "fds": len(fds),
                "cpu_s": process_cpu_seconds(pid),
                "udp_drops": sum(drops.get(link[8:-1], 0) for link in links
                                 if link.startswith("socket:["))}
    except (OSError, KeyError, ValueError, IndexError):
        return None


def shm_files() -> int:
    return sum(1 for name in os.listdir("/dev/shm") if "fastrtps" in name or "fastdds" in name)


def soak(minutes: float, sample: float, scenario: str, folder: Path,
         domain: int | None = None) -> dict:
    seconds = minutes * 60.0
    bag = folder / "soak"
    runner = subprocess.Popen(
        [sys.executable, str(ROOT / "launch_fad.py"), "--scenario", scenario, "--mode",
         "realtime", "--duration", str(seconds), "--bag", str(bag), "--json",
         "--no-analysis"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        cwd=ROOT, env={**bench_env(77), **({} if domain is None else
                                           {"ROS_DOMAIN_ID": str(domain)})})
    shm_before = shm_files()
    start = time.monotonic()
    samples: list[tuple[float, dict[str, dict]]] = []
    roles: dict[str, int] = {}
    shm_peak = shm_before
    while runner.poll() is None and time.monotonic() - start < seconds + 120.0:
        time.sleep(sample)
        roles.update(children(runner.pid))
        drops = udp_drops()
        now = {role: reading(pid, drops) for role, pid in roles.items()}
        samples.append((time.monotonic() - start, {r: v for r, v in now.items() if v}))
        shm_peak = max(shm_peak, shm_files())
    try:
        out, err = runner.communicate(timeout=180)
    except subprocess.TimeoutExpired:
        runner.kill()
        out, err = runner.communicate()
    summary = json.loads(out.strip().splitlines()[-1]) if out.strip() else {"error": err[-300:]}
    return {"summary": summary, "samples": samples, "bag": bag, "seconds": seconds,
            "shm": {"before": shm_before, "during": shm_peak, "after": shm_files()}}


def per_process(samples: list[tuple[float, dict[str, dict]]], seconds: float,
                sample: float) -> dict:
    """Each process's figures over the run: from the first sample after SETTLE (or a fifth
    of the run, if shorter) to the last one before the run's end (not its shutdown)."""
    out = {}
    fifth = seconds / 5.0
    everyone = {r for _, row in samples for r in row}
    # while the whole graph ran: not its shutdown, nor the runner's reading of the bag then
    running = [(t, row) for t, row in samples if set(row) == everyone and t <= seconds - sample]
    for role in everyone:
        rows = [(t, row[role]) for t, row in running]
        if not rows:
            continue
        first = next(((t, r) for t, r in rows if t >= min(SETTLE, fifth)), rows[0])[1]
        last = rows[-1][1]
        early = [(t, r) for t, r in rows if t <= fifth]
        late = [(t, r) for t, r in rows if t >= seconds - fifth]

        def rate(part):
            return None if len(part) < 2 else round(
                (part[-1][1]["cpu_s"] - part[0][1]["cpu_s"]) / (part[-1][0] - part[0][0]), 4)
        settled = [(t, r["rss_kib"] / 1024.0) for t, r in rows if t >= min(SETTLE, fifth)]
        slope = float(np.polyfit(*zip(*settled), 1)[0]) * 3600.0 if len(settled) > 2 else None
        out[role] = {"rss_growth_mib": round((last["rss_kib"] - first["rss_kib"]) / 1024.0, 2),
                     "rss_slope_mib_per_hour": None if slope is None else round(slope, 2),
                     "seconds_running": round(rows[-1][0], 1),
                     "peak_rss_mib": round(max(r["hwm_kib"] for _, r in rows) / 1024.0, 1),
                     "fds": [first["fds"], last["fds"]],
                     "threads": [first["threads"], last["threads"]],
                     "udp_drops": last["udp_drops"],
                     "cpu_per_s_first_fifth": rate(early), "cpu_per_s_last_fifth": rate(late)}
    return out


def bag_check(bag: Path) -> dict:
    from fad_analysis.bag.report import analyse, read_bag
    data = read_bag(bag)
    report = analyse(bag, data)
    return {"problems": report["problems"], "messages": dict(data.counts)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--minutes", type=float, default=60.0)
    parser.add_argument("--sample", type=float, default=10.0)
    parser.add_argument("--scenario", default="paper")
    parser.add_argument("--json", action="store_true")
    parser.add_argument("--domain", type=int, help="ROS_DOMAIN_ID (default: from the pid)")
    parser.add_argument("--keep", type=Path, metavar="DIR",
                        help="record the bag in DIR/soak and keep it (for `play`, rosbags)")
    args = parser.parse_args()
    if args.keep is not None and (args.keep / "soak").exists():
        parser.error(f"{args.keep / 'soak'} exists already: pick another --keep folder")
    with contextlib.ExitStack() as stack:
        folder = args.keep or Path(stack.enter_context(tempfile.TemporaryDirectory()))
        folder.mkdir(parents=True, exist_ok=True)
        run = soak(args.minutes, args.sample, args.scenario, folder, args.domain)
        checked = bag_check(run["bag"]) if run["bag"].exists() else {"problems": ["no bag"]}
    summary = run["summary"]
    plant = summary.get("health", {}).get("fad_plant", {})
    ticks = int(plant.get("ticks", 0)) or 1
    late = int(plant.get("late_commands", 0)) + int(plant.get("late_hand_positions", 0))
    result = {"minutes": args.minutes, "scenario": args.scenario,
              "safe_state": summary.get("error"), "ticks": ticks,
              "skipped_ticks": int(plant.get("skipped_ticks", 0)),
              "late_answers_percent": round(100.0 * late / ticks, 4),
              "bag_problems": checked["problems"], "bag_messages": checked.get("messages"),
              "shm_files": run["shm"], "processes": per_process(run["samples"], run["seconds"],
                                            args.sample)}
    if args.json:
        print(json.dumps(result))
        return
    print(f"realtime `{args.scenario}` with --bag, {args.minutes:g} min: {ticks} ticks, "
          f"{result['skipped_ticks']} skipped, late answers {result['late_answers_percent']} "
          f"%, safe state: {result['safe_state'] or 'none'}; bag: "
          f"{'; '.join(result['bag_problems']) or 'complete'}; /dev/shm files "
          f"{run['shm']['before']} before, {run['shm']['after']} after\n")
    print("| process | RSS growth after 1 min (MiB) | RSS trend (MiB/h) | peak RSS (MiB) "
          "| fds after 1 min -> end | threads after 1 min -> end | CPU s/s first fifth "
          "| CPU s/s last fifth | UDP datagrams dropped |")
    print("|---|---|---|---|---|---|---|---|---|")
    for role, p in sorted(result["processes"].items()):
        print(f"| {role} | {p['rss_growth_mib']} | {p['rss_slope_mib_per_hour']} "
              f"| {p['peak_rss_mib']} "
              f"| {p['fds'][0]} -> {p['fds'][1]} | {p['threads'][0]} -> {p['threads'][1]} "
              f"| {p['cpu_per_s_first_fifth']} | {p['cpu_per_s_last_fifth']} "
              f"| {p['udp_drops']} |")


if __name__ == "__main__":
    main()
