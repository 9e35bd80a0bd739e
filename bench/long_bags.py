"""`fad-analysis bag` of long records: 60 s, 10 min and 1 h of the `paper` lift at 1 kHz,
made with the per-tick scheme (`run_scheme`) and fad's own bag writer (the tests' helper,
tests/bag_support.py), each report timed with its peak memory (GNU time), capped at
10 s per minute of record and 4 GiB (bench/edge_cases.py's `run`). Writing the hour takes
about 12 minutes; the bags are kept in --folder to be timed again.

    python bench/long_bags.py [--minutes 1 10 60] [--folder DIR]
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT / "tests"), str(ROOT / "bench")]

from edge_cases import CLI, run  # noqa: E402


def make_bag(path: Path, seconds: float) -> None:
    import numpy as np
    from bag_support import TICK_TOPICS, write_bag
    from fad_analysis.theory.scheme import run_scheme
    from fad_msgs_py.params import defaults
    from fad_msgs_py.scenarios import load_scenario
    from fad_msgs_py.topics import FORCE_SENSOR, HUMAN_STATE, MOTOR_FORCE, PLANT_STATE
    p = {**defaults(), **load_scenario("paper"), "duration": seconds}
    scheme = run_scheme(p)
    stamps = np.arange(scheme.t.size, dtype=np.int64) * 1_000_000
    write_bag(path, {topic: stamps for topic in TICK_TOPICS}, p,
              {PLANT_STATE: scheme.y_e, FORCE_SENSOR: scheme.force_sensor,
               MOTOR_FORCE: scheme.motor_force, HUMAN_STATE: scheme.y_h})


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--minutes", type=float, nargs="+", default=[1.0, 10.0, 60.0])
    parser.add_argument("--folder", default=str(ROOT / "bench" / "long_bags"))
    args = parser.parse_args()
    folder = Path(args.folder)
    folder.mkdir(exist_ok=True)
    print("| record | bag MB | exit | wall s | s per minute of record | peak MiB |")
    print("|---|---|---|---|---|---|")
    for minutes in args.minutes:
        bag = folder / f"paper_{minutes:g}min"
        if not (bag / "metadata.yaml").is_file():
            make_bag(bag, minutes * 60.0)
        size = sum(f.stat().st_size for f in bag.iterdir()) / 1e6
        code, _, wall, peak = run([*CLI, "bag", str(bag)], dict(os.environ),
                                  limit=10.0 * minutes + 30.0)
        print(f"| {minutes:g} min | {size:.0f} | {code} | {wall:.1f} | {wall / minutes:.1f} | "
              f"{peak:.0f} |", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
