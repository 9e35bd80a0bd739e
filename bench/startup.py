"""Where a run's start-up goes: from the runner's launch to each node's first log line
(imports, rclpy's start, parameters) and to the plant's first tick (discovery, matching).

    python bench/startup.py [--runs 3] [--mode realtime|lockstep] [--root DIR]

Each run is a 2 s `paper` run with `--logs` and `--series`; the first tick is the first
carriage state's stamp (wall time in realtime; in lockstep the stamp is sim time, so the
first state's arrival is not known and only the first log lines and the whole run are
given). `--root`: another checkout's runner, to compare side by side. Prints a JSON line
per run.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
_STAMP = re.compile(r"\[\w+\] \[(\d+\.\d+)\]")  # rcutils' default format: [LEVEL] [stamp]


def one_run(root: Path, mode: str, domain: int) -> dict:
    env = {**os.environ, "ROS_DOMAIN_ID": str(domain), "OPENBLAS_NUM_THREADS": "1",
           "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}
    with tempfile.TemporaryDirectory(prefix="fad_startup_") as folder:
        out = Path(folder)
        launched = time.time()
        run = subprocess.run([sys.executable, str(root / "launch_fad.py"), "--mode", mode,
                              "--duration", "2", "--no-analysis", "--logs", str(out / "logs"),
                              "--series", str(out / "series.npz")],
                             env=env, cwd=root, capture_output=True, text=True, timeout=300)
        ended = time.time()
        first_log = {}
        for log in sorted((out / "logs").glob("*.log")):
            stamps = (_STAMP.match(line) for line in log.read_text().splitlines())
            first = next((float(m[1]) for m in stamps if m), None)
            if first is not None:
                first_log[log.stem] = round(first - launched, 2)
        result = {"mode": mode, "exit": run.returncode, "first_log_s": first_log,
                  "run_s": round(ended - launched, 2)}
        if mode == "realtime" and (out / "series.npz").exists():
            stamps = np.load(out / "series.npz")["fad_plant_joint_states_stamp_ns"]
            result["first_tick_s"] = round(stamps[0] * 1e-9 - launched, 2)
    return result


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--runs", type=int, default=3)
    parser.add_argument("--mode", choices=("realtime", "lockstep"), default="realtime")
    parser.add_argument("--root", type=Path, default=ROOT)
    args = parser.parse_args()
    if not (args.root / "launch_fad.py").is_file():
        sys.exit(f"startup: --root {args.root}: no launch_fad.py there")
    for run in range(args.runs):
        print(json.dumps(one_run(args.root, args.mode, 100 + (os.getpid() + run) % 100)),
              flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
