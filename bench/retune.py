"""Runtime parameter sets on a realtime graph, as `ros2 param set` makes them: does the
device trip?

    python bench/retune.py [--runs 3] [--sets 20] [--duration 60] [--bag]
                           [--variant "set:KEY=VALUE env:NAME=VALUE root:DIR" ...] [--logs DIR]
                           [--json]

Each run is a realtime `paper` run of the runner. Once its loop runs, `--sets` setters are
started one after the other, each a new process with a node of its own that sets the
controller's K_A or the human's operator (one parameter, or four in one request) and
exits: a new participant joining the graph, a service call, a /parameter_events message,
a participant leaving, which is what `ros2 param set` costs a running graph. Per run:
the sets answered, the runner's exit and error line, the plant's skipped ticks and worst
tick lateness, each node's longest starvation. Each `--variant` is a way to run the
graph (`set:` a runner `--set`, `env:` a variable of the runner's and its nodes'
environment, `root:` another checkout's runner, e.g. a worktree of an older commit); the
runs of several variants are interleaved, to compare them side by side. None: the graph as shipped.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
SETS = [  # (node, settings): alternating, so that the operator stays near the paper's
    ("fad_controller", {"KA": 130.0}),
    ("fad_human", {"Gv": 0.31}),
    ("fad_controller", {"KA": 125.0}),
    ("fad_human", {"Gp": 2.05, "Gv": 0.30, "K": 4.1, "B": 0.9}),
    ("fad_human", {"Gp": 2.0, "K": 4.0, "B": 0.89}),
]
SETTER = """
import sys, json, rclpy
from rcl_interfaces.srv import SetParameters
from rclpy.parameter import Parameter
node_name, settings = sys.argv[1], json.loads(sys.argv[2])
rclpy.init()
node = rclpy.create_node("fad_bench_setter")
client = node.create_client(SetParameters, f"/{node_name}/set_parameters")
if not client.wait_for_service(timeout_sec=20.0):
    sys.exit(f"/{node_name}/set_parameters never appeared")
future = client.call_async(SetParameters.Request(
    parameters=[Parameter(k, value=v).to_parameter_msg() for k, v in settings.items()]))
rclpy.spin_until_future_complete(node, future, timeout_sec=10.0)
print(json.dumps([r.successful for r in future.result().results] if future.done() else None))
"""


def one_run(domain: int, sets: int, duration: float, bag: bool, variant: dict,
            logs: Path | None) -> dict:
    env = {**os.environ, "ROS_DOMAIN_ID": str(domain),
           "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST", "OPENBLAS_NUM_THREADS": "1"}
    with tempfile.TemporaryDirectory(prefix="fad_retune_") as folder:
        root = variant["root"]
        command = [sys.executable, str(root / "launch_fad.py"), "--mode", "realtime",
                   "--duration", str(duration), "--json", "--no-analysis"]
        for setting in variant["set"]:
            command += ["--set", setting]
        if bag:
            command += ["--bag", f"{folder}/bag"]
        if logs:
            logs.mkdir(parents=True, exist_ok=True)
            command += ["--logs", str(logs)]
        runner = subprocess.Popen(command, env={**env, **variant["env"]}, cwd=root,
                                  stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        answers, started = [], time.monotonic()
        time.sleep(10.0)  # the loop runs 6-8 s after the start
        for index in range(sets):
            if runner.poll() is not None:
                break
            node, settings = SETS[index % len(SETS)]
            setter = subprocess.run([sys.executable, "-c", SETTER, node, json.dumps(settings)],
                                    env=env, capture_output=True, text=True, timeout=60)
            answers.append(json.loads(setter.stdout) if setter.returncode == 0 else None)
        finished = time.monotonic() - started
        out, err = runner.communicate(timeout=duration + 120)
    summary = json.loads(out.strip().splitlines()[-1]) if out.strip() else {}
    health = summary.get("health", {})
    plant = health.get("fad_plant", {})
    error = next((line for line in err.splitlines() if line.startswith("error")), "")
    return {
        "exit": runner.returncode, "error": error[:200],
        "sets_answered": sum(1 for a in answers if a and all(a)),
        "sets_tried": len(answers), "sets_within_run": finished < duration,
        "skipped_ticks": int(plant.get("skipped_ticks", -1)),
        "tick_lateness_max_us": float(plant.get("tick_lateness_max_us", "nan")),
        "longest_starvation_ms": {name.removeprefix("fad_"): int(h.get("longest_starvation_ms", 0))
                                  for name, h in health.items()},
    }


def parse_variant(text: str) -> dict:
    variant = {"text": text, "set": [], "env": {}, "root": ROOT}
    for token in text.split():
        kind, _, setting = token.partition(":")
        if kind == "set":
            variant["set"].append(setting)
        elif kind == "root" and (Path(setting) / "launch_fad.py").is_file():
            variant["root"] = Path(setting)
        elif kind == "env" and "=" in setting:
            name, _, value = setting.partition("=")
            variant["env"][name] = value
        else:
            raise SystemExit(f"retune: bad variant token {token!r} (set:KEY=VALUE, "
                             "env:NAME=VALUE or root:DIR of a checkout)")
    return variant


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--runs", type=int, default=3)
    parser.add_argument("--sets", type=int, default=20)
    parser.add_argument("--duration", type=float, default=60.0)
    parser.add_argument("--bag", action="store_true")
    parser.add_argument("--variant", action="append", default=[])
    parser.add_argument("--logs", type=Path, help="keep each run's node logs in DIR/run_N")
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    variants = [parse_variant(text) for text in args.variant or [""]]
    results = []
    for run in range(args.runs):
        for variant in variants:
            domain = 100 + (os.getpid() + len(results)) % 100
            result = {"variant": variant["text"],
                      **one_run(domain, args.sets, args.duration, args.bag, variant,
                                args.logs and args.logs / f"run_{len(results)}")}
            results.append(result)
            if not args.json:
                print(json.dumps(result), flush=True)
    if args.json:
        print(json.dumps(results))
    return 0


if __name__ == "__main__":
    sys.exit(main())
