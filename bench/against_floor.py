"""The graph against the floor of its own topology (bench/floor.py), side by side.

    python bench/against_floor.py [--repeats N] [--mode lockstep|realtime|both] [--bag]
                                  [--window]

Each repeat runs, interleaved, the bare probe and the graph, each a short and a long time;
CPU per tick is the long run's CPU less the short run's (start-up and teardown cancel) over
the ticks between, per process: the probe's as each role reports it when its work is done,
the graph's from the runner (`cpu_seconds`, its nodes read from /proc as the run ends,
before they stop; its own observer): neither counts the DDS teardown. In
lockstep the probe has one all-topics reader, as the graph has the runner's observer; with
`--bag` the probe gets a second reader, as the graph gets the recorder. In realtime the
probe's roles take the graph's default `realtime_priority` (SCHED_FIFO) once samples flow,
as the graph's nodes do: SCHED_OTHER, the bare human cost 1.2x what it did in FIFO (its
threads preempted, 1.8 involuntary context switches a tick).

`--window` (realtime only): one run of each instead of two, and CPU per tick over a
steady window of it, the same way for both: each process's CPU time read from /proc
WINDOW_AFTER s after all three loop processes turned SCHED_FIFO (samples flow) and
WINDOW s later, over WINDOW s x the rate. One run's noise, not two runs' difference.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from chaos import LOOP  # noqa: E402
from isolation import bench_env, spread  # noqa: E402
from soak import children  # noqa: E402
from fad_msgs_py.params import defaults  # noqa: E402

SHORT, LONG = 2.0, 12.0  # s of ticks at 1 kHz
WINDOW_AFTER, WINDOW = 3.0, 10.0  # s (`--window`); its runs last WINDOW_RUN s of ticks
WINDOW_RUN = 30.0
# the graph's processes by the graph's names: the runner (its observer) and its nodes, as
# bench/soak.py's `children` finds them
GRAPH_ROLES = {"runner": "fad_observer", **LOOP, "fad_analysis": "fad_analysis"}
# the probe's roles, by the graph's process names
ROLE_NAMES = {"plant": "fad_plant", "human": "fad_human", "controller": "fad_controller",
              "reader": "fad_observer", "reader2": "fad_analysis"}


def floor_run(mode: str, ticks: int, readers: int, offset: int, fifo: int = 0) -> dict:
    out = subprocess.run([sys.executable, str(ROOT / "bench" / "floor.py"), "run", mode,
                          str(ticks), "--readers", str(readers), "--fifo", str(fifo)],
                         capture_output=True,
                         text=True, timeout=600, env=bench_env(offset))
    if out.returncode != 0:
        raise RuntimeError(f"floor.py: {out.stderr.strip()}")
    return json.loads(out.stdout)


def graph_run(mode: str, seconds: float, bag: str | None, offset: int) -> dict:
    args = [sys.executable, str(ROOT / "launch_fad.py"), "--json", "--no-analysis",
            "--mode", mode, "--duration", str(seconds), *(["--bag", bag] if bag else [])]
    out = subprocess.run(args, capture_output=True, text=True, timeout=600, cwd=ROOT,
                         env=bench_env(offset))
    if out.returncode != 0:
        raise RuntimeError(f"launch_fad.py: {out.stderr.strip()[-400:]}")
    return json.loads(out.stdout.strip().splitlines()[-1])


def per_tick_us(short: dict, long: dict, ticks: float) -> dict[str, float]:
    return {name: round((long[name] - short[name]) / ticks * 1e6, 1) for name in long
            if name in short}


def one_repeat(mode: str, bag_folder: str | None, offset: int) -> dict:
    """One side-by-side pair: {'floor': {...}, 'graph': {...}} with ticks/s and CPU/tick."""
    readers = 2 if bag_folder else 1
    ticks = (LONG - SHORT) * 1000
    # in realtime the graph's threads run in SCHED_FIFO once samples flow: so do the probe's
    fifo = defaults()["realtime_priority"] if mode == "realtime" else 0
    floor = [floor_run(mode, int(s * 1000), readers, offset, fifo) for s in (SHORT, LONG)]
    graph = [graph_run(mode, s, f"{bag_folder}/{offset}_{s:g}" if bag_folder else None,
                       offset + 1) for s in (SHORT, LONG)]
    floor_cpu = {ROLE_NAMES[r]: v for r, v in
                 per_tick_us(floor[0]["cpu_s"], floor[1]["cpu_s"], ticks).items()}
    return {"floor": {"ticks_per_s": floor[1]["ticks_per_s"], "cpu_us": floor_cpu},
            "graph": {"ticks_per_s": round(1000 * (graph[1].get("real_time_factor") or 0), 1)
                      if mode == "lockstep" else None,
                      "cpu_us": per_tick_us(graph[0]["cpu_seconds"], graph[1]["cpu_seconds"],
                                            ticks),
                      "error": graph[1].get("error")}}


def _roles(top: int, floor: bool) -> dict[str, int]:
    """{the graph's name: pid} of the processes of `top`: the graph's runner and nodes, or
    the probe's roles (`floor.py ROLE ...`, children of `floor.py run`)."""
    if not floor:
        return {GRAPH_ROLES[m]: pid for m, pid in children(top).items() if m in GRAPH_ROLES}
    found = {}
    for pid in Path(f"/proc/{top}/task/{top}/children").read_text().split():
        try:
            words = Path(f"/proc/{pid}/cmdline").read_bytes().decode(errors="replace")
        except OSError:
            continue
        role = ROLE_NAMES.get((words.split("\0") + ["", "", ""])[2])
        if role:
            found[role] = int(pid)
    return found


def _fifo(pid: int) -> bool:
    return int(Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[38]) == 1


def window_run(command: list[str], floor: bool, offset: int, folder: str) -> dict:
    """{role: CPU us per tick} over the steady window of one run of `command`."""
    from fad_runner.capacity import process_cpu_seconds
    with open(Path(folder) / f"{offset}.out", "w") as out:
        proc = subprocess.Popen(command, stdout=out, stderr=subprocess.STDOUT, cwd=ROOT,
                                env=bench_env(offset))
    try:
        deadline = time.monotonic() + 120
        while True:
            if proc.poll() is not None or time.monotonic() > deadline:
                raise RuntimeError(f"{command[1]}: no steady loop ({proc.poll()})")
            roles = _roles(proc.pid, floor)
            try:
                if all(name in roles and _fifo(roles[name]) for name in LOOP.values()):
                    break
            except OSError:
                pass
            time.sleep(0.05)
        time.sleep(WINDOW_AFTER)
        before = {name: process_cpu_seconds(pid) for name, pid in roles.items()}
        started = time.monotonic()
        time.sleep(WINDOW)
        after = {name: process_cpu_seconds(pid) for name, pid in roles.items()}
        ticks = (time.monotonic() - started) * defaults()["rate"]
        if proc.poll() is not None:
            raise RuntimeError(f"{command[1]}: ended inside the window")
        proc.wait(timeout=600)
    finally:
        if proc.poll() is None:  # past its limit or a failure above: stopped, by its pid
            proc.kill()
            proc.wait()
    return per_tick_us(before, after, ticks)


def window_repeat(bag_folder: str | None, offset: int, folder: str) -> dict:
    """`one_repeat` over steady windows (realtime)."""
    fifo = defaults()["realtime_priority"]
    floor = window_run([sys.executable, str(ROOT / "bench" / "floor.py"), "run", "realtime",
                        str(int(WINDOW_RUN * 1000)), "--readers", "2" if bag_folder else "1",
                        "--fifo", str(fifo)], True, offset, folder)
    graph = window_run([sys.executable, str(ROOT / "launch_fad.py"), "--json", "--no-analysis",
                        "--mode", "realtime", "--duration", str(WINDOW_RUN),
                        *(["--bag", f"{bag_folder}/{offset}"] if bag_folder else [])],
                       False, offset + 1, folder)
    return {"floor": {"ticks_per_s": None, "cpu_us": floor},
            "graph": {"ticks_per_s": None, "cpu_us": graph, "error": None}}


def compare(mode: str, repeats: int, bag: bool = False, offset: int = 0,
            window: bool = False) -> list[dict]:
    import tempfile
    with tempfile.TemporaryDirectory() as folder:
        if window:
            return [window_repeat(folder if bag else None, offset + 3 * r, folder)
                    for r in range(repeats)]
        return [one_repeat(mode, folder if bag else None, offset + 3 * r)
                for r in range(repeats)]


def rows(runs: list[dict], mode: str) -> list[str]:
    """Markdown rows: per process the floor, the graph and their ratio per repeat."""
    out = ["| process | floor, us per tick | graph, us per tick | graph / floor |",
           "|---|---|---|---|"]
    names = [n for n in runs[0]["graph"]["cpu_us"] if n in runs[0]["floor"]["cpu_us"]]
    for name in names:
        floor = [r["floor"]["cpu_us"][name] for r in runs]
        graph = [r["graph"]["cpu_us"][name] for r in runs]
        out.append(f"| {name} | {spread(floor)} | {spread(graph)} | "
                   f"{spread([g / f for g, f in zip(graph, floor)])} |")
    if mode == "lockstep":
        floor = [r["floor"]["ticks_per_s"] for r in runs]
        graph = [r["graph"]["ticks_per_s"] for r in runs]
        out.append(f"| ticks/s | {spread(floor)} | {spread(graph)} | "
                   f"{spread([g / f for g, f in zip(graph, floor)])} |")
    errors = sorted({r["graph"]["error"] for r in runs if r["graph"]["error"]})
    return out + ([""] + [f"graph run ended with: {e}" for e in errors] if errors else [])


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--mode", choices=("lockstep", "realtime", "both"), default="both")
    parser.add_argument("--bag", action="store_true", help="the graph with --bag, the "
                        "probe with a second reader")
    parser.add_argument("--window", action="store_true", help="realtime: CPU per tick over "
                        "a steady window of one run each")
    args = parser.parse_args()
    if args.window and args.mode != "realtime":
        parser.error("--window needs --mode realtime")
    for mode in (("lockstep", "realtime") if args.mode == "both" else (args.mode,)):
        print(f"### {mode}{', --bag' if args.bag else ''}"
              f"{f', a {WINDOW:g} s window' if args.window else ''}\n")
        print("\n".join(rows(compare(mode, args.repeats, args.bag, window=args.window),
                             mode)) + "\n")


if __name__ == "__main__":
    main()
