"""A seeded storm of faults, each injected into a fresh graph and judged by what the graph
said (issue 31, part 1; a first set of kinds).

    python bench/chaos.py [--seed S] [--faults N] [--mode {lockstep,realtime}] [--json]
                          [--kinds K1,K2] [--judge FILE]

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
  param_storm  100 valid sets of K_A one after the other (about 100/s): every one
               accepted, no fault.
  intruder     a second writer on the motor command: one plausible sample, or a stream
               for 2 s (tests/probes/inject.py): the plant's safe state, naming the writers.
  bad_inputs   a second writer of NaN, absurd and malformed samples on the hand and
               force-sensor topics: refused and counted on the readers' health, no fault.
  stop_recorder  SIGSTOP of the recorder for 0.5-10 s: no loop fault and no skipped tick,
               the bag says what it lacks.
  kill_recorder  SIGKILL of the recorder: the runner warns that recording failed, no loop
               fault and no skipped tick, the bag holds what was written.
  thief        bench/cpu_thief.py taking 40 % of each core for 3 s: no fault blamed on a
               peer (a safe state only if it says the node was itself starved).
  disk_full    the bag on a 64 MiB tmpfs of its own (root only), which another writer fills
               to 0-2 MiB of free space: the recording stops, said at once ("recording
               stopped: the disk ..."), no loop fault and no skipped tick; the bag is
               closed and names the stop as its problem (lockstep: the run ends there).
Every run records (`--bag`): after it, the bag by the report's own checks: "complete"
(every loop message the runner's observer counted, no problem), "loss said" (the report
names a problem), "loss unsaid" (fewer messages than the observer's and no problem), or
"unreadable". Verdicts: "true" (what should be said was, naming the right node), "wrong
culprit" (a fault reported, naming another node), "not reported", "false alarm" (a fault
where there should be none), "refusal missing" (a bad parameter accepted), "loop hurt" (a
fault that must cost the loop nothing, a retune, a bad sample or the recorder's, put it
in its safe state, however explained; or the recorder's cost it ticks), "not run" (the
graph never ran, or a probe hung). Prints a markdown table of counts per kind and verdict,
and each fault's line.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT), str(ROOT / "bench")]

from isolation import bench_env  # noqa: E402
from soak import children  # noqa: E402

LOOP = {"fad_plant_sim": "fad_plant", "fad_human_model": "fad_human",
        "fad_control": "fad_controller"}  # module: node name
KINDS = ("stop_node", "kill_node", "stall_graph", "param_valid", "param_bad", "param_storm",
         "intruder", "bad_inputs", "stop_recorder", "kill_recorder", "thief", "disk_full")
#: kinds that must cost the loop nothing: a safe state after one is "loop hurt", even one
#: that names a starvation (a retune or a recorder that trips the device hurts its user)
HARMLESS = ("param_valid", "param_bad", "param_storm", "bad_inputs", "stop_recorder",
            "kill_recorder", "disk_full")
#: kinds after which the loop must go on: no safe state, unless it names a starvation
#: (the machine did stall: the safe state protects the device, and says why)
NO_FAULT = HARMLESS + ("stall_graph", "thief")
AFTER = 6.0  # s of run after the injection: trip, linger, and the runner's end
DISK_MIB = 64  # the disk_full kind's tmpfs
SET_PARAM = ROOT / "tests" / "probes" / "set_param.py"
INJECT = ROOT / "tests" / "probes" / "inject.py"
THIEF = ROOT / "bench" / "cpu_thief.py"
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
    if kind == "intruder":
        fault["samples"] = "one" if rng.uniform() < 0.5 else "stream"
    if kind == "stop_recorder":
        fault["seconds"] = round(float(np.exp(rng.uniform(np.log(0.5), np.log(10.0)))), 3)
    if kind == "disk_full":
        fault["left_mib"] = round(float(rng.uniform(0.0, 2.0)), 2)
    return fault


def graph_pids(runner: subprocess.Popen, limit: float = 60.0) -> dict[str, int]:
    """{node name: pid} of the runner's three loop nodes and its recorder (`fad_analysis`),
    once all have started."""
    named = {**LOOP, "fad_analysis": "fad_analysis"}
    deadline = time.monotonic() + limit
    while time.monotonic() < deadline and runner.poll() is None:
        found = {named[m]: pid for m, pid in children(runner.pid).items() if m in named}
        if len(found) == len(named):
            return found
        time.sleep(0.1)
    raise RuntimeError("the graph's nodes never all started")


def probe(script: Path, *args: str, env: dict, timeout: float = 90.0) -> dict:
    """Run a probe; the JSON it printed last, or why it printed none."""
    done = subprocess.run([sys.executable, str(script), *args], capture_output=True,
                          text=True, timeout=timeout, cwd=ROOT, env=env)
    if done.returncode != 0 or not done.stdout.strip():
        return {"probe_error": done.stderr.strip()[-300:]}
    return {"answer": json.loads(done.stdout.strip().splitlines()[-1])}


def signal_all(pids, sig: signal.Signals) -> None:
    """`sig` to each pid still there: the runner, ending a run that tripped, continues and
    stops a node we stopped before we continue it."""
    for pid in pids:
        try:
            os.kill(pid, sig)
        except ProcessLookupError:
            pass


def fill(disk: Path, left: int = 0) -> int:
    """Another program takes the free space of `disk` but `left` bytes; how many it took."""
    target, taken = max(0, shutil.disk_usage(disk).free - left), 0
    with open(disk / "filler", "ab", buffering=0) as filler:
        with contextlib.suppress(OSError):  # the bag grew meanwhile: the disk is full
            while taken < target:
                taken += filler.write(bytes(min(1 << 20, target - taken)))
    return taken


@contextlib.contextmanager
def small_disk(folder: Path, mib: int = DISK_MIB):
    """A tmpfs of `mib` MiB at `folder` (RuntimeError where mount is not allowed),
    unmounted after."""
    folder.mkdir()
    mounted = subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={mib}M", "tmpfs",
                              str(folder)], capture_output=True, text=True)
    if mounted.returncode != 0:
        raise RuntimeError(f"cannot mount a tmpfs for the bag: {mounted.stderr.strip()}")
    try:
        yield folder
    finally:
        subprocess.run(["umount", "-l", str(folder)], check=False)


def inject(fault: dict, pids: dict[str, int], env: dict, disk: Path | None = None) -> dict:
    """Do it; what the injection itself saw (a parameter's answer, a probe's report)."""
    kind = fault["kind"]
    loop = [pid for name, pid in pids.items() if name in LOOP.values()]
    if kind in ("stop_node", "stall_graph", "stop_recorder"):
        stopped = {"stop_node": [pids.get(fault.get("node"))], "stall_graph": loop,
                   "stop_recorder": [pids["fad_analysis"]]}[kind]
        signal_all(stopped, signal.SIGSTOP)
        time.sleep(fault["seconds"])
        signal_all(stopped, signal.SIGCONT)
    elif kind in ("kill_node", "kill_recorder"):
        signal_all([pids[fault.get("node", "fad_analysis")]], signal.SIGKILL)
    elif kind in ("param_valid", "param_bad"):
        seen = probe(SET_PARAM, "fad_controller", f"KA={fault.get('KA', -5.0)!r}", env=env)
        return {"answer": seen["answer"][0]} if "answer" in seen else seen
    elif kind == "param_storm":
        values = [f"KA={120.0 + (i % 10):.1f}" for i in range(100)]
        seen = probe(SET_PARAM, "fad_controller", *values, env=env)
        if "answer" in seen:
            refused = [a for a in seen["answer"] if not a["successful"]]
            return {"answer": {"successful": not refused and len(seen["answer"]) == 100,
                               "reason": "; ".join(a["reason"] for a in refused[:3])}}
        return seen
    elif kind == "intruder":
        how = ("sneak", "1") if fault["samples"] == "one" else ("rogue", "2")
        return probe(INJECT, *how, env=env)
    elif kind == "bad_inputs":
        return probe(INJECT, "bad-inputs", env=env)
    elif kind == "thief":
        return {"thief_code": subprocess.run([sys.executable, str(THIEF), "0.4", "3"],
                                             capture_output=True, timeout=60).returncode}
    elif kind == "disk_full":
        return {"filled_mib": round(fill(disk, int(fault["left_mib"] * 2**20)) / 2**20, 1)}
    return {}


def inject_into(runner: subprocess.Popen, fault: dict, env: dict,
                disk: Path | None = None) -> dict:
    """Once the graph runs, the fault at its time; what the injection saw, and when the
    run ended by itself (None: not within AFTER s). `disk`: the bag's own, if it has one."""
    pids = graph_pids(runner)
    running = subprocess.run([sys.executable, str(TOPIC_RATE), "/fad/plant/joint_states",
                              "0.5", "0.5"], capture_output=True, text=True, timeout=90,
                             cwd=ROOT, env=env)
    if running.returncode != 0:
        raise RuntimeError(f"the loop never ran: {running.stderr.strip()[-300:]}")
    time.sleep(fault["at"])
    started = time.monotonic()
    seen = inject(fault, pids, env, disk)
    ended_at = None
    while time.monotonic() - started < AFTER + fault.get("seconds", 0.0):
        if runner.poll() is not None:
            ended_at = time.monotonic() - started
            break
        time.sleep(0.05)
    return {**seen, "ended_after_s": None if ended_at is None else round(ended_at, 2)}


def run_one(fault: dict, mode: str, offset: int, folder: Path) -> dict:
    if fault["kind"] != "disk_full":
        return run_graph(fault, mode, offset, folder / f"fault{offset}")
    try:
        with small_disk(folder / f"disk{offset}") as disk:
            return run_graph(fault, mode, offset, disk / "bag", disk)
    except RuntimeError as error:
        return {**fault, "not_run": str(error), "verdict": "not run"}


def run_graph(fault: dict, mode: str, offset: int, bag: Path, disk: Path | None = None
              ) -> dict:
    env = bench_env(offset)
    runner = subprocess.Popen(
        [sys.executable, str(ROOT / "launch_fad.py"), "--scenario", "paper", "--mode", mode,
         "--duration", "600", "--no-analysis", "--json", "--bag", str(bag)],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=ROOT, env=env)
    seen: dict = {}
    try:
        try:
            seen = inject_into(runner, fault, env, disk)
        except (RuntimeError, subprocess.TimeoutExpired) as error:  # the storm goes on
            seen = {"not_run": str(error)[-300:]}
    finally:
        if runner.poll() is None:
            runner.send_signal(signal.SIGINT)
        try:
            out, err = runner.communicate(timeout=90)
        except subprocess.TimeoutExpired:
            runner.kill()
            out, err = runner.communicate()
    summary = runner_summary(out)
    health = summary.get("health", {})
    plant = health.get("fad_plant", {})
    seen.update(code=runner.returncode, said=said(err),
                bag=bag_verdict(bag, summary.get("messages")), health=health,
                skipped_ticks=int(plant.get("skipped_ticks", 0)),
                late_answers=int(plant.get("late_commands", 0))
                + int(plant.get("late_hand_positions", 0)))
    shutil.rmtree(bag, ignore_errors=True)
    return {**fault, **seen, "verdict": verdict(fault, mode, seen)}


def runner_summary(runner_stdout: str) -> dict:
    """The runner's JSON summary (its last line), or {} when it printed none."""
    try:
        summary = json.loads(runner_stdout.strip().splitlines()[-1])
    except (IndexError, ValueError):
        return {}
    return summary if isinstance(summary, dict) else {}


def bag_verdict(bag: Path, observed: dict | None) -> str:
    """The bag by the report's own checks, against the runner's observer's counts
    (`observed`, per topic; None without a summary)."""
    from soak import bag_check
    try:
        checked = bag_check(bag)
    except Exception as error:  # noqa: BLE001 - what the bench reports, whatever it is
        return f"unreadable: {str(error)[:120]}"
    if checked["problems"]:
        return "loss said: " + "; ".join(checked["problems"])[:300]
    if observed is None:
        return "complete"  # no summary to compare with (the runner failed before it)
    short = [t for t, n in observed.items() if checked["messages"].get(t, 0) < n]
    return "loss unsaid" if short else "complete"


def said(stderr: str) -> str:
    """The runner's report of the failure (its lines naming a fault), or ''."""
    lines = [line.strip() for line in stderr.splitlines()
             if ("reported a fault" in line or "was killed" in line or "exited with" in line
                 or "stalled" in line or "error:" in line or "recording failed" in line)
             and "error: interrupted" not in line]  # our own SIGINT, ending the run
    return " | ".join(lines)[:600]


def _names(text: str) -> set[str]:
    return {name for name in LOOP.values() if name in text}


def verdict(fault: dict, mode: str, seen: dict) -> str:
    if seen.get("not_run"):
        return "not run"  # the graph never ran, or a probe hung: no fault was injected
    kind, text = fault["kind"], seen.get("said", "")
    # a recorder's failure is not a loop fault (realtime: a warning, the run goes on;
    # lockstep: the run ends at once, exit 1, to be rerun)
    loop_text = " | ".join(part for part in text.split(" | ")
                           if "recording failed" not in part)
    faulted = bool(loop_text) or (seen.get("code") not in (0, 130) and not text)
    if kind in HARMLESS and faulted:
        return "loop hurt"  # a safe state, however it is explained
    if kind in ("param_valid", "param_bad", "param_storm"):
        answer = seen.get("answer")
        if answer is None:
            return "not reported"  # the setter got no answer
        if kind == "param_bad" and answer["successful"]:
            return "refusal missing"
        if kind != "param_bad" and not answer["successful"]:
            return "false alarm"
    if kind == "intruder":
        if not faulted:
            return "not reported"
        return "true" if "motor commands refused" in text else "wrong culprit"
    if kind in ("stop_recorder", "kill_recorder", "disk_full") and seen.get("skipped_ticks"):
        return "loop hurt"  # the recorder must cost the loop nothing (issue 31, part 3)
    if kind == "kill_recorder" and "recording failed" not in text:
        return "not reported"
    if kind == "disk_full" and "recording stopped: the disk" not in text:
        return "not reported"
    if kind == "bad_inputs":
        rejected = any(key.startswith("rejected") for values in seen.get("health", {}).values()
                       for key in values)
        if not faulted and not rejected:
            return "not reported"
    if kind in NO_FAULT or (kind == "stop_node" and mode == "lockstep"):
        if not faulted or "itself starved" in loop_text:
            return "true"
        return "false alarm"
    if not faulted:
        return "not reported"
    return "true" if fault["node"] in _names(text) else "wrong culprit"


def table(results: list[dict]) -> str:
    verdicts = ("true", "wrong culprit", "not reported", "false alarm", "refusal missing",
                "loop hurt", "not run")
    bags = ("complete", "loss said", "loss unsaid", "unreadable")
    rows = ["| kind | faults | " + " | ".join(verdicts) + " | bag: " + " | ".join(bags) + " |",
            "|---|---|" + "---|" * (len(verdicts) + len(bags))]
    for kind in KINDS:
        mine = [r for r in results if r["kind"] == kind]
        if mine:
            rows.append(f"| {kind} | {len(mine)} | " + " | ".join(
                str(sum(r["verdict"] == v for r in mine)) for v in verdicts) + " | " +
                " | ".join(str(sum(r.get("bag", "").startswith(b) for r in mine))
                           for b in bags) + " |")
    return "\n".join(rows)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seed", type=int, default=31)
    parser.add_argument("--faults", type=int, default=10)
    parser.add_argument("--mode", choices=("lockstep", "realtime"), default="realtime")
    parser.add_argument("--kinds", help=f"comma-separated, of {', '.join(KINDS)}")
    parser.add_argument("--json", action="store_true")
    parser.add_argument("--judge", type=Path, metavar="FILE",
                        help="judge again the faults a run printed on stderr (one JSON line "
                        "each; --mode as they ran) with these rules, and print the table")
    args = parser.parse_args()
    if args.judge:
        try:
            lines = [json.loads(line) for line in args.judge.read_text().splitlines()
                     if line.startswith("{")]
        except (OSError, ValueError) as error:
            parser.error(f"cannot read the faults of {args.judge}: {error}")
        results = [{**r, "verdict": verdict(r, args.mode, r)} for r in lines]
        print(f"{args.mode}, {len(results)} faults judged again from {args.judge}\n\n"
              f"{table(results)}")
        return
    kinds = tuple(args.kinds.split(",")) if args.kinds else KINDS
    unknown = sorted(set(kinds) - set(KINDS))
    if unknown:
        parser.error(f"unknown kind(s) {', '.join(unknown)}: choose from {', '.join(KINDS)}")
    rng = np.random.default_rng(args.seed)
    results = []
    with tempfile.TemporaryDirectory() as folder:
        for number in range(args.faults):
            fault = draw(rng, kinds)
            result = run_one(fault, args.mode, 200 + number, Path(folder))
            results.append(result)
            print(json.dumps(result), file=sys.stderr, flush=True)
    if args.json:
        print(json.dumps({"seed": args.seed, "mode": args.mode, "results": results}))
    else:
        print(f"{args.mode}, seed {args.seed}, {args.faults} faults\n\n{table(results)}")


if __name__ == "__main__":
    main()
