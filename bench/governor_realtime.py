"""The K_A governor on the wall clock (by hand; issue 28).

    python bench/governor_realtime.py [--scenario NAME] [--repeats N] [--seconds S]

Each repeat runs, interleaved, realtime NAME (a governed scenario) with `--bag` for S
seconds with the governor and tracking off, then as the scenario has them: for each, the
plant's late answers and skipped ticks and whether it ended in a safe state; with the
governor, how many decisions the bag holds, how late each was (its log time less its
window's end) and the gains it set. Prints a markdown table.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT), str(ROOT / "bench")]

from isolation import spread  # noqa: E402
from tracking import one_run  # noqa: E402

OFF = {"governor": "false", "track_every": 0.0}


def decisions(bag: Path) -> dict:
    """The governor's decisions in the bag: how many, their lateness (s) after the end of
    their window, and the distinct gains."""
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    from fad_analysis.bag.governor_log import decisions_in
    from fad_msgs_py.names import GOVERNOR, PLANT_STATE
    lateness, gains, origin = [], [], None
    with AnyReader([bag], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
        first = [c for c in reader.connections if c.topic == PLANT_STATE]
        for _, log_time, _ in reader.messages(connections=first):
            origin = log_time  # the carriage's first state: tick 0 on the wall clock
            break
        chosen = [c for c in reader.connections if c.topic == GOVERNOR]
        for connection, log_time, raw in reader.messages(connections=chosen):
            message = reader.deserialize(raw, connection.msgtype)
            for decision in decisions_in(message, lambda s: s.sec * 10**9 + s.nanosec):
                gains.append(decision["KA"])
                if origin is not None:
                    lateness.append((log_time - origin) * 1e-9
                                    - (decision["window_tick"] + 1) * 1e-3)
    return {"decisions": len(gains), "lateness_s": lateness,
            "gains": sorted({g for g in gains if g is not None}),
            "no_gain": sum(g is None for g in gains)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default="cocontraction_governed")
    parser.add_argument("--repeats", type=int, default=2)
    parser.add_argument("--seconds", type=float, default=20.0)
    args = parser.parse_args()
    runs: dict[str, list[dict]] = {"off": [], "on": []}
    with tempfile.TemporaryDirectory() as folder:
        for repeat in range(args.repeats):
            for index, (name, sets) in enumerate((("off", OFF), ("on", {}))):
                run = one_run(args.seconds, sets, Path(folder), 40 + 2 * repeat + index,
                              args.scenario)
                if name == "on":
                    run.update(decisions(run["bag"]))
                runs[name].append(run)
                print(f"{name}: {({k: v for k, v in run.items() if k != 'bag'})}",
                      file=sys.stderr, flush=True)
    print(f"realtime `{args.scenario}`, {args.seconds:g} s, --bag\n")
    print("| governor | late answers % | skipped ticks | safe state | bag complete "
          "| worker CPU, cores | decisions | decision lateness after its window (s) "
          "| gains set |\n|---|---|---|---|---|---|---|---|---|")
    for name, rows in runs.items():
        on = name == "on"
        count = "; ".join(str(r["decisions"]) for r in rows) if on else "-"
        late = spread([x for r in rows for x in r["lateness_s"]]) if on else "-"
        gains = "; ".join(", ".join(f"{g:.4g}" for g in r["gains"]) for r in rows) if on else "-"
        worker = spread([r["worker_cpu_s"] / r["run_s"] for r in rows
                         if r["worker_cpu_s"] is not None])
        print(f"| {name} | {spread([r['late_answers_percent'] for r in rows])} "
              f"| {spread([r['skipped_ticks'] for r in rows])} "
              f"| {sum(r['safe_state'] for r in rows)} of {len(rows)} "
              f"| {sum(not r['bag_problems'] for r in rows)} of {len(rows)} | {worker} "
              f"| {count} | {late} | {gains} |")
    for name, rows in runs.items():
        for r in rows:
            if r.get("error"):
                print(f"\n{name}: {r['error']}")
            for problem in r["bag_problems"]:
                print(f"\n{name}, the bag: {problem}")


if __name__ == "__main__":
    main()
