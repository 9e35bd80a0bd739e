"""Realtime on a slower machine: the floor of the topology against the graph, side by side,
with bench/cpu_thief.py taking a share of every millisecond on each core.

    python bench/floor_thief.py [--repeats N] [--seconds S] [--shares 0,0.4,0.5]

Each repeat runs, for each share, the bare probe (bench/floor.py realtime, two all-topics
readers in the places of the runner's observer and the recorder, its loop roles in
SCHED_FIFO 50 as the graph's) and then the graph (`paper --bag`, the runner's observer, a
separate subscriber on the force sensor: run_all.bench_realtime). Whether the floor holds
is judged by what the graph's plant watches: an answer topic silent for longer than the
graph's stale_timeout (20 ms) is where the graph goes to its safe state. Prints a markdown
table for BENCHMARKS.md.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from against_floor import floor_run  # noqa: E402
from cpu_thief import thief  # noqa: E402
from isolation import spread  # noqa: E402
from run_all import bench_realtime  # noqa: E402

FIFO = 50  # the graph's default realtime_priority


def floor_row(share: float, seconds: float, offset: int) -> dict:
    with thief(share):
        floor = floor_run("realtime", int(seconds * 1000), 2, offset, fifo=FIFO)
    lost = sum(floor["readers_missing"].values()) + floor.get("answers_missing", 0)
    return {"held": floor["silences_over_stale_timeout"] == 0 and not lost,
            "samples_lost": lost,
            "late_answers_percent": floor["late_answers_percent"],
            "longest_silence_ms": floor["longest_answer_silence_ms"],
            "tick_lateness_p99_us": floor["tick_lateness_p99_us"],
            "tick_lateness_max_us": floor["tick_lateness_max_us"]}


def graph_row(share: float, seconds: float, offset: int) -> dict:
    graph = bench_realtime(seconds, [], offset, share)
    return {"held": graph["run"] == "completed" and not graph["bag_problems"],
            "late_answers_percent": graph["late_answers_percent"],
            "ticks_per_s_by_stamp": graph["ticks_per_s_by_stamp"],
            "tick_lateness_p99_us": graph["plant_tick_lateness_p99_us"],
            "tick_lateness_max_us": graph["plant_tick_lateness_max_us"],
            "capacity_share": graph["capacity_share"],
            # the report's own checks of the bag: each problem names what it lacks
            "samples_lost": f"{graph['bag_problems']} bag problems" if graph["bag_problems"]
            else 0}


def table(runs: dict[tuple[str, float], list[dict]]) -> list[str]:
    lines = ["| probe | thief s | held | late answers % | tick lateness p99 (us) "
             "| tick lateness max (us) | longest answer silence (ms) | capacity share | lost |",
             "|---|---|---|---|---|---|---|---|---|"]
    for (probe, share), rows in runs.items():
        def column(key):
            values = [row[key] for row in rows if row.get(key) is not None]
            return spread(values) if values else "-"
        held = sum(row["held"] for row in rows)
        lines.append(f"| {probe} | {share:g} | {held} of {len(rows)} "
                     f"| {column('late_answers_percent')} | {column('tick_lateness_p99_us')} "
                     f"| {column('tick_lateness_max_us')} | {column('longest_silence_ms')} "
                     f"| {column('capacity_share')} "
                     f"| {'; '.join(str(row['samples_lost']) for row in rows)} |")
    return lines


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--seconds", type=float, default=30.0)
    parser.add_argument("--shares", default="0,0.4,0.5")
    args = parser.parse_args()
    shares = [float(share) for share in args.shares.split(",")]
    runs: dict[tuple[str, float], list[dict]] = {}
    for repeat in range(args.repeats):
        for index, share in enumerate(shares):
            offset = 10 * repeat + index
            runs.setdefault(("floor", share), []).append(floor_row(share, args.seconds, offset))
            runs.setdefault(("graph", share), []).append(graph_row(share, args.seconds, offset))
            print(f"repeat {repeat + 1}, s = {share:g}: floor {runs['floor', share][-1]}; "
                  f"graph {runs['graph', share][-1]}", file=sys.stderr, flush=True)
    print("\n".join(table(dict(sorted(runs.items(), key=lambda item: item[0][::-1])))))


if __name__ == "__main__":
    main()
