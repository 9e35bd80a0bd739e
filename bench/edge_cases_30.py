"""The cases of issue 30, each run as a user would (bench/edge_cases.py's `run`: exit code,
last line, wall time, peak memory), against this checkout or another (--root, e.g. a
worktree of af35f22, the commit the issue was filed on, for "before"). Each case is capped
at --limit seconds; the bags it needs are made once in --folder by this checkout (the
scheme and fad's bag writer, tests/bag_support.py, and the runner for the graph's runs).

    python bench/edge_cases_30.py [--root DIR] [--folder DIR] [--limit S] [--only TEXT]

Two cases need a signal while the command runs; this file runs them itself:
    python bench/edge_cases_30.py --interrupt SECONDS -- COMMAND...   # SIGINT after SECONDS
    python bench/edge_cases_30.py --kill-child MODULE SECONDS -- RUNNER...  # SIGKILL a node
"""

from __future__ import annotations

import argparse
import os
import shutil
import signal
import struct
import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(HERE / "tests"), str(HERE / "bench")]

from edge_cases import KEYS, run  # noqa: E402

# The line that carries a case's answer, by the start of its label (default: KEYS)
ANSWER_LINES = {"1 sampled": ("stable K_A:", "largest stable K_A"),
                "2 sampled --critical-delay": ("critical equal delay", "d_c"),
                "2 sampled": ("spectral radius",),
                "7 critical-delay": ("Critical equal delay", "d_c does not exist")}
TWO_BANDS = ["--rate", "1000", "--d1", "0.11", "--d2", "0.06", "--set", "Gp=1.0", "--set",
             "Gv=0.3", "--set", "K=6.0", "--set", "B=1.5"]


def make_bags(folder: Path, env: dict) -> dict[str, Path]:
    """The records the cases read, made once: a 65 s `identify` record and a 10 s `paper`
    lift from the scheme; damaged copies of the lift; a tripped graph run (K_A = 1e5)."""
    import numpy as np
    from bag_support import TICK_TOPICS, write_bag
    from fad_analysis.theory.scheme import run_scheme
    from fad_msgs_py.params import defaults
    from fad_msgs_py.scenarios import load_scenario
    from fad_msgs_py.topics import FORCE_SENSOR, HUMAN_STATE, MOTOR_FORCE, PLANT_STATE
    bags = {name: folder / name for name in ("identify", "paper", "tripped", "paper150")}
    scenario = {"identify": "identify", "paper": "paper", "paper150": "paper"}
    durations = {"paper": 10.0, "paper150": 150.0}
    for name in scenario:
        if not (bags[name] / "metadata.yaml").is_file():
            p = {**defaults(), **load_scenario(scenario[name]),
                 **({"duration": durations[name]} if name in durations else {})}
            scheme = run_scheme(p)
            stamps = np.arange(scheme.t.size, dtype=np.int64) * 1_000_000
            write_bag(bags[name], {topic: stamps for topic in TICK_TOPICS}, p,
                      {PLANT_STATE: scheme.y_e, FORCE_SENSOR: scheme.force_sensor,
                       MOTOR_FORCE: scheme.motor_force, HUMAN_STATE: scheme.y_h})
    if not (bags["tripped"] / "metadata.yaml").is_file():
        subprocess.run([sys.executable, str(HERE / "launch_fad.py"), "--scenario", "fig5_gv111",
                        "--bag", str(bags["tripped"])], env=env, cwd=HERE, capture_output=True,
                       timeout=300)
    mcap = next(bags["paper"].glob("*.mcap")).name

    def damaged(name: str, change) -> Path:
        target = folder / name
        if not target.exists():
            shutil.copytree(bags["paper"], target)
            change(target)
        return target

    def flip_summary(target: Path) -> None:
        blob = bytearray((target / mcap).read_bytes())
        (start,) = struct.unpack_from("<Q", blob, len(blob) - 8 - 9 - 20 + 9)
        for i in range(start + 100, start + 300):
            blob[i] ^= 0xFF
        (target / mcap).write_bytes(bytes(blob))

    def flip_identify(target: Path) -> None:
        file = next(target.glob("*.mcap"))
        blob = bytearray(file.read_bytes())
        for i in range(len(blob) // 3, len(blob) // 3 + 200):
            blob[i] ^= 0xFF
        file.write_bytes(bytes(blob))
    bags["footer cut"] = damaged("footer_cut", lambda t: (t / mcap).write_bytes(
        (t / mcap).read_bytes()[:-100]))
    bags["garbage metadata"] = damaged("garbage_metadata", lambda t: (
        t / "metadata.yaml").write_text("}}} not: [yaml\n"))
    bags["summary flipped"] = damaged("summary_flipped", flip_summary)
    bags["stray a_old.mcap"] = damaged("stray", lambda t: (t / "a_old.mcap").write_bytes(
        (t / mcap).read_bytes()[:200_000]))
    if not (folder / "identify_flipped").exists():
        shutil.copytree(bags["identify"], folder / "identify_flipped")
        flip_identify(folder / "identify_flipped")
    bags["identify flipped"] = folder / "identify_flipped"
    (folder / "dup.yaml").write_text("KA: 100\nKA: 200\n")
    return bags


def cases(root: Path, bags: dict[str, Path], folder: Path) -> list[tuple[str, list[str]]]:
    cli = [sys.executable, "-m", "fad_analysis.cli"]
    runner = [sys.executable, str(root / "launch_fad.py")]
    shutil.rmtree(folder / "killed_recorder", ignore_errors=True)  # the runner's own bag
    return [
        ("1 sampled --max-gain, two bands", cli + ["sampled", *TWO_BANDS, "--max-gain"]),
        ("1 sampled --d1 0.09 --d2 0.07 --max-gain",
         cli + ["sampled", "--d1", "0.09", "--d2", "0.07", "--max-gain"]),
        ("2 sampled, two-band operator at K_A 30", cli + ["sampled", *TWO_BANDS, "--set", "KA=30"]),
        ("2 sampled --set KA=1e5", cli + ["sampled", "--set", "KA=1e5"]),
        ("2 sampled --critical-delay", cli + ["sampled", "--critical-delay"]),
        ("3 bag of a tripped run (K_A 1e5)", cli + ["bag", str(bags["tripped"])]),
        ("4 bag of a 65 s identify record", cli + ["bag", str(bags["identify"])]),
        ("4 bag of it, 200 bytes flipped", cli + ["bag", str(bags["identify flipped"])]),
        ("5 bag, footer cut", cli + ["bag", str(bags["footer cut"])]),
        ("5 bag, garbage metadata.yaml", cli + ["bag", str(bags["garbage metadata"])]),
        ("5 bag, summary flipped", cli + ["bag", str(bags["summary flipped"])]),
        ("5 bag, stray a_old.mcap", cli + ["bag", str(bags["stray a_old.mcap"])]),
        ("5 bag --set KA=3000", cli + ["bag", str(bags["paper"]), "--set", "KA=3000"]),
        ("6 identify --fix d1=0.09 --fix d2=0.07",
         cli + ["identify", str(bags["identify"]), "--fix", "d1=0.09", "--fix", "d2=0.07"]),
        ("7 critical-delay --max-delay 0.1", cli + ["critical-delay", "--max-delay", "0.1"]),
        ("8 launch_fad.py --scenario fig5_gv03", runner + ["--scenario", "fig5_gv03"]),
        ("8 launch_fad.py --bag /proc/x", runner + ["--duration", "1", "--bag", "/proc/x"]),
        ("8 identify --plot /proc/x.png",
         cli + ["identify", str(bags["identify"]), "--plot", "/proc/x.png"]),
        ("8 sweep --num 200 --to 100 (rows shown)",
         ["bash", "-c", " ".join(cli) + " sweep --num 200 --to 100 | wc -l"]),
        ("8 simulate --method rk4-1ms --step 0.0001",
         cli + ["simulate", "--method", "rk4-1ms", "--step", "0.0001"]),
        ("4 bag of a 150 s scheme record", cli + ["bag", str(bags["paper150"])]),
        ("4 Ctrl-C 2 s into the 65 s identify record's report",
         [sys.executable, __file__, "--interrupt", "2", "--", *cli, "bag",
          str(bags["identify"])]),
        ("8 launch_fad.py --scenario fig5_gv111", runner + ["--scenario", "fig5_gv111"]),
        ("8 launch_fad.py --series /proc/x.npz",
         runner + ["--duration", "1", "--series", "/proc/x.npz"]),
        ("8 realtime recorder SIGKILLed 6 s into 12 s",
         [sys.executable, __file__, "--kill-child", "fad_analysis.ros.node", "6", "--",
          *runner, "--mode", "realtime", "--duration", "12", "--bag",
          str(folder / "killed_recorder")]),
        ("8 KA=100000, the runner's last-second force, then the bag's",
         ["bash", "-c", f"rm -rf {folder}/ka1e5; A=$({' '.join(runner)} --set KA=100000 "
          f"--duration 3 --bag {folder}/ka1e5 2>&1 "
          "| grep -o 'human force: [-0-9.]* N over [^(]*'); "
          f"B=$({' '.join(cli)} bag {folder}/ka1e5 | grep -o 'human force [-0-9.]* N'); "
          'echo "runner: $A / bag: $B"']),
        ("8 sweep --param mode", cli + ["sweep", "--param", "mode"]),
        ("8 chart --n1 1", cli + ["chart", "--n1", "1"]),
        ("8 sampled --max-rate 5", cli + ["sampled", "--max-rate", "5"]),
        ("8 sampled --max-rate 3e6", cli + ["sampled", "--max-rate", "3e6"]),
        ("8 simulate --duration 60 (600 000 RK4 steps, the most)",
         cli + ["simulate", "--duration", "60"]),
        ("8 simulate --duration 200", cli + ["simulate", "--duration", "200"]),
        ("8 --set KA=0x10", cli + ["routh", "--set", "KA=0x10"]),
        ("8 --params with a duplicate key", cli + ["routh", "--params", str(folder / "dup.yaml")]),
    ]


def with_signal(argv: list[str]) -> int:
    """`--interrupt S -- CMD`: SIGINT to CMD after S s. `--kill-child MODULE S -- RUNNER`:
    SIGKILL to the runner's child running MODULE after S s. Prints how the command ended
    and its last line of stderr; exits with its code."""
    split = argv.index("--")
    options, command = argv[:split], argv[split + 1:]
    # SIGINT as a terminal gives it: a shell's background job inherits it ignored
    child = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                             preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    time.sleep(float(options[-1]))
    if options[0] == "--interrupt":
        child.send_signal(signal.SIGINT)
        sent = time.monotonic()
    else:
        sys.path.insert(0, str(HERE / "tests"))
        from graph_support import child_pid
        os.kill(child_pid(child, options[1]), signal.SIGKILL)
        sent = time.monotonic()
    out, err = child.communicate()
    lines = [line for line in (err or out).splitlines() if line.strip()] or [""]
    print(f"ended {time.monotonic() - sent:.1f} s after the signal: {lines[-1]}", file=sys.stderr)
    return child.returncode


def main() -> int:
    if sys.argv[1:2] in (["--interrupt"], ["--kill-child"]):
        return with_signal(sys.argv[1:])
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--root", default=str(HERE), help="the checkout whose code runs")
    parser.add_argument("--folder", default=str(HERE / "bench" / "edge_bags"))
    parser.add_argument("--limit", type=float, default=60.0)
    parser.add_argument("--only", help="the cases whose label holds TEXT (A|B: either)")
    args = parser.parse_args()
    root, folder = Path(args.root).resolve(), Path(args.folder)
    folder.mkdir(exist_ok=True)
    env = {**os.environ, "ROS_DOMAIN_ID": str(100 + os.getpid() % 100),
           "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST", "PYTHONPATH": str(root)}
    bags = make_bags(folder, env)
    print(f"| case ({root.name}) | exit | last line | wall s | peak MiB |\n|---|---|---|---|---|")
    for label, argv in cases(root, bags, folder):
        if args.only and not any(part in label for part in args.only.split("|")):
            continue
        keys = next((keys for start, keys in ANSWER_LINES.items() if label.startswith(start)),
                    KEYS)
        code, line, wall, peak = run(argv, env, limit=args.limit, cwd=root, keys=keys)
        print(f"| {label} | {code} | {line.replace('|', '/')} | {wall:.1f} | {peak:.0f} |",
              flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
