"""Time of `fad-analysis identify` on the `identify` scenario's 65 s record (by hand).

    python bench/identify.py [--repeats N]

Simulates the record once with the per-tick scheme (the graph equals it bit for bit),
writes it as a bag with only the device's topics, then times `identify_bag` N times and
prints the median and the range, beside a bare baseline measured in the same run (one
DFT pair of the record), so that a slow day shows as such.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests"))

from bag_support import write_bag  # noqa: E402
from fad_analysis.operator.report import identify_bag  # noqa: E402
from fad_analysis.theory.scheme import run_scheme  # noqa: E402
from fad_core.tick import period_ns  # noqa: E402
from fad_msgs_py.params import defaults  # noqa: E402
from fad_msgs_py.scenarios import load_scenario  # noqa: E402
from fad_msgs_py.topics import FORCE_SENSOR, PLANT_STATE  # noqa: E402


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    p = {**defaults(), **load_scenario("identify")}
    start = time.perf_counter()
    run = run_scheme(p)
    simulated = time.perf_counter() - start
    stamps = np.arange(run.t.size, dtype=np.int64) * period_ns(p["rate"])
    with tempfile.TemporaryDirectory() as folder:
        bag = Path(folder) / "bag"
        write_bag(bag, {PLANT_STATE: stamps, FORCE_SENSOR: stamps}, p,
                  {PLANT_STATE: run.y_e, FORCE_SENSOR: run.force_sensor})
        times, baseline = [], []
        for _ in range(args.repeats):
            start = time.perf_counter()
            np.fft.rfft(run.force_sensor), np.fft.rfft(run.y_e)
            baseline.append(time.perf_counter() - start)
            start = time.perf_counter()
            doc = identify_bag(bag)
            times.append(time.perf_counter() - start)
    print(f"scheme record of {p['duration']:g} s: simulated in {simulated:.1f} s")
    print(f"identify_bag: median {statistics.median(times):.2f} s, range "
          f"{min(times):.2f}-{max(times):.2f} s over {len(times)} runs "
          f"(baseline DFT pair: median {1e3 * statistics.median(baseline):.2f} ms); "
          f"identifiable {doc['identifiable']}")


if __name__ == "__main__":
    main()
