"""A seeded storm of faults, each injected into a fresh graph and judged by what the graph
said (issue 31, part 1; a first set of kinds).

    python bench/chaos.py [--seed S] [--faults N] [--mode {lockstep,realtime}] [--json]
                          [--kinds K1,K2]

Each fault gets a fresh `paper` graph (`--no-analysis`, `--json`), injected at a random
time 2-5 s after a reader saw the loop run, the run lasting AFTER s more. Kinds and
what the graph should say:
  stop_node    SIGSTOP of one loop node for 0.05-3 s. Realtime: the safe state, naming
               the stopped node (its topic silent, with its publisher). Lockstep: nothing
               (the loop waits; a stop is shorter than `lockstep_timeout`).
  kill_node    SIGKILL of one loop node: the run fails naming it ("... was killed by
               SIGKILL").
  stall_graph  SIGSTOP of the three loop nodes together for 0.05-3 s (a machine stall):
               no fault blamed on a peer; a safe state only if it says the node was
               itself starved.
  param_valid  `set_parameters` of K_A to a stable 100-150 on fad_controller: accepted,
               no fault.
  param_bad    K_A = -5 (outside its rule): refused with a reason, no fault.
Verdicts: "true" (what should be said was, naming the right node), "wrong culprit" (a
fault reported, naming another node), "not reported", "false alarm" (a fault where there
should be none), "refusal missing" (a bad parameter accepted). Prints a markdown table of
counts per kind and verdict, and each fault's line.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT), str(ROOT / "bench")]

from isolation import bench_env  # noqa: E402
from soak import children  # noqa: E402

LOOP = {"fad_plant_sim": "fad_plant", "fad_human_model": "fad_human",
        "fad_control": "fad_controller"}  # module: node name
KINDS = ("stop_node", "kill_node", "stall_graph", "param_valid", "param_bad")
AFTER = 6.0  # s of run after the injection: trip, linger, and the runner's end
SET_PARAM = ROOT / "tests" / "probes" / "set_param.py"
TOPIC_RATE = ROOT / "tests" / "probes" / "topic_rate.py"


def draw(rng: np.random.Generator, kinds: tuple[str, ...]) -> dict:
    """One fault of the schedule: its kind, when (s after the loop runs), its target and
    its length."""
    kind = str(rng.choice(kinds))
    fault = {"kind": kind, "at": round(float(rng.uniform(2.0, 5.0)), 2)}
    if kind in ("stop_node", "kill_node"):
        fault["node"] = str(rng.choice(sorted(LOOP.values())))
    if kind in ("stop_node", "stall_graph"):
        fault["seconds"] = round(float(np.exp(rng.uniform(np.log(0.05), np.log(3.0)))), 3)
    if kind == "param_valid":
        fault["KA"] = round(float(rng.uniform(100.0, 150.0)), 1)
    return fault


def loop_pids(runner: subprocess.Popen, limit: float = 60.0) -> dict[str, int]:
    """{node name: pid} of the runner's three loop nodes, once all have started."""
    deadline = time.monotonic() + limit
    while time.monotonic() < deadline and runner.poll() is None:
        found = {LOOP[m]: pid for m, pid in children(runner.pid).items() if m in LOOP}
        if len(found) == 3:
            return found
        time.sleep(0.1)
    raise RuntimeError("the graph's loop nodes never all started")


def signal_all(pids, sig: signal.Signals) -> None:
    """`sig` to each pid still there: the runner, ending a run that tripped, continues and
    stops a node we stopped before we continue it."""
    for pid in pids:
        try:
            os.kill(pid, sig)
        except ProcessLookupError:
            pass


def inject(fault: dict, pids: dict[str, int], env: dict) -> dict:
    """Do it; what the injection itself saw (a parameter's answer)."""
    kind = fault["kind"]
    if kind in ("stop_node", "stall_graph"):
        stopped = [pids[fault["node"]]] if kind == "stop_node" else list(pids.values())
        signal_all(stopped, signal.SIGSTOP)
        time.sleep(fault["seconds"])
        signal_all(stopped, signal.SIGCONT)
    elif kind == "kill_node":
        signal_all([pids[fault["node"]]], signal.SIGKILL)
    else:
        value = fault.get("KA", -5.0)
        answer = subprocess.run([sys.executable, str(SET_PARAM), "fad_controller",
                                 f"KA={value!r}"], capture_output=True, text=True,
                                timeout=90, cwd=ROOT, env=env)
        if answer.returncode != 0:
            return {"answer": None, "probe_error": answer.stderr.strip()[-200:]}
        return {"answer": json.loads(answer.stdout.strip().splitlines()[-1])[0]}
    return {}


def run_one(fault: dict, mode: str, offset: int) -> dict:
    env = bench_env(offset)
    runner = subprocess.Popen(
        [sys.executable, str(ROOT / "launch_fad.py"), "--scenario", "paper", "--mode", mode,
         "--duration", "600", "--no-analysis", "--json"], stdout=subprocess.PIPE,
        stderr=subprocess.PIPE, text=True, cwd=ROOT, env=env)
    seen: dict = {}
    try:
        pids = loop_pids(runner)
        running = subprocess.run([sys.executable, str(TOPIC_RATE), "/fad/plant/joint_states",
                                  "0.5", "0.5"], capture_output=True, text=True, timeout=90,
                                 cwd=ROOT, env=env)
        if running.returncode != 0:
            raise RuntimeError(f"the loop never ran: {running.stderr.strip()[-300:]}")
        time.sleep(fault["at"])
        started = time.monotonic()
        seen = inject(fault, pids, env)
        ended_at = None
        while time.monotonic() - started < AFTER + fault.get("seconds", 0.0):
            if runner.poll() is not None:
                ended_at = time.monotonic() - started
                break
            time.sleep(0.05)
        seen["ended_after_s"] = None if ended_at is None else round(ended_at, 2)
    finally:
        if runner.poll() is None:
            runner.send_signal(signal.SIGINT)
        try:
            out, err = runner.communicate(timeout=90)
        except subprocess.TimeoutExpired:
            runner.kill()
            out, err = runner.communicate()
    seen.update(code=runner.returncode, said=said(err))
    return {**fault, **seen, "verdict": verdict(fault, mode, seen)}


def said(stderr: str) -> str:
    """The runner's report of the failure (its lines naming a fault), or ''."""
    lines = [line.strip() for line in stderr.splitlines()
             if ("reported a fault" in line or "was killed" in line or "exited with" in line
                 or "stalled" in line or "error:" in line)
             and "error: interrupted" not in line]  # our own SIGINT, ending the run
    return " | ".join(lines)[:600]


def _names(text: str) -> set[str]:
    return {name for name in LOOP.values() if name in text}


def verdict(fault: dict, mode: str, seen: dict) -> str:
    kind, text = fault["kind"], seen.get("said", "")
    faulted = seen.get("code") not in (0, 130) or bool(text)
    if kind in ("param_valid", "param_bad"):
        answer = seen.get("answer")
        if answer is None:
            return "not reported"  # the setter got no answer
        if kind == "param_bad" and answer["successful"]:
            return "refusal missing"
        if kind == "param_valid" and not answer["successful"]:
            return "false alarm"
        return "false alarm" if faulted else "true"
    if kind == "stall_graph" or (kind == "stop_node" and mode == "lockstep"):
        if not faulted or "itself starved" in text:
            return "true"
        return "false alarm"
    if not faulted:
        return "not reported"
    return "true" if fault["node"] in _names(text) else "wrong culprit"


def table(results: list[dict]) -> str:
    verdicts = ("true", "wrong culprit", "not reported", "false alarm", "refusal missing")
    rows = ["| kind | faults | " + " | ".join(verdicts) + " |",
            "|---|---|" + "---|" * len(verdicts)]
    for kind in KINDS:
        mine = [r for r in results if r["kind"] == kind]
        if mine:
            rows.append(f"| {kind} | {len(mine)} | " + " | ".join(
                str(sum(r["verdict"] == v for r in mine)) for v in verdicts) + " |")
    return "\n".join(rows)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seed", type=int, default=31)
    parser.add_argument("--faults", type=int, default=10)
    parser.add_argument("--mode", choices=("lockstep", "realtime"), default="realtime")
    parser.add_argument("--kinds", help=f"comma-separated, of {', '.join(KINDS)}")
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    kinds = tuple(args.kinds.split(",")) if args.kinds else KINDS
    unknown = sorted(set(kinds) - set(KINDS))
    if unknown:
        parser.error(f"unknown kind(s) {', '.join(unknown)}: choose from {', '.join(KINDS)}")
    rng = np.random.default_rng(args.seed)
    results = []
    for number in range(args.faults):
        fault = draw(rng, kinds)
        result = run_one(fault, args.mode, 200 + number)
        results.append(result)
        print(json.dumps(result), file=sys.stderr, flush=True)
    if args.json:
        print(json.dumps({"seed": args.seed, "mode": args.mode, "results": results}))
    else:
        print(f"{args.mode}, seed {args.seed}, {args.faults} faults\n\n{table(results)}")


if __name__ == "__main__":
    main()
