"""The graph against the floor of its own topology (bench/floor.py), side by side.

    python bench/against_floor.py [--repeats N] [--mode lockstep|realtime|both]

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
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from isolation import bench_env, spread  # noqa: E402
from fad_msgs_py.params import defaults  # noqa: E402

SHORT, LONG = 2.0, 12.0  # s of ticks at 1 kHz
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


def compare(mode: str, repeats: int, bag: bool = False, offset: int = 0) -> list[dict]:
    import tempfile
    with tempfile.TemporaryDirectory() as folder:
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
    args = parser.parse_args()
    for mode in (("lockstep", "realtime") if args.mode == "both" else (args.mode,)):
        print(f"### {mode}{', --bag' if args.bag else ''}\n")
        print("\n".join(rows(compare(mode, args.repeats, args.bag), mode)) + "\n")


if __name__ == "__main__":
    main()
