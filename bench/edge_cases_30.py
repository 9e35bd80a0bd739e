"""The cases of issue 30, each run as a user would (bench/edge_cases.py's `run`: exit code,
last line, wall time, peak memory), against this checkout or another (--root, e.g. a
worktree of af35f22, the commit the issue was filed on, for "before"). Each case is capped
at --limit seconds; the bags it needs are made once in --folder by this checkout (the
scheme and fad's bag writer, tests/bag_support.py, and the runner for the graph's runs).

    python bench/edge_cases_30.py [--root DIR] [--folder DIR] [--limit S] [--only TEXT]
"""

from __future__ import annotations

import argparse
import os
import shutil
import struct
import subprocess
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(HERE / "tests"), str(HERE / "bench")]

from edge_cases import run  # noqa: E402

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
    bags = {name: folder / name for name in ("identify", "paper", "tripped")}
    for name in ("identify", "paper"):
        if not (bags[name] / "metadata.yaml").is_file():
            p = {**defaults(), **load_scenario(name), **({"duration": 10.0} if name == "paper"
                                                        else {})}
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
        ("8 --set KA=0x10", cli + ["routh", "--set", "KA=0x10"]),
        ("8 --params with a duplicate key", cli + ["routh", "--params", str(folder / "dup.yaml")]),
    ]


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--root", default=str(HERE), help="the checkout whose code runs")
    parser.add_argument("--folder", default=str(HERE / "bench" / "edge_bags"))
    parser.add_argument("--limit", type=float, default=60.0)
    parser.add_argument("--only")
    args = parser.parse_args()
    root, folder = Path(args.root).resolve(), Path(args.folder)
    folder.mkdir(exist_ok=True)
    env = {**os.environ, "ROS_DOMAIN_ID": str(100 + os.getpid() % 100),
           "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST", "PYTHONPATH": str(root)}
    bags = make_bags(folder, env)
    print(f"| case ({root.name}) | exit | last line | wall s | peak MiB |\n|---|---|---|---|---|")
    for label, argv in cases(root, bags, folder):
        if args.only and args.only not in label:
            continue
        code, line, wall, peak = run(argv, env, limit=args.limit, cwd=root)
        print(f"| {label} | {code} | {line.replace('|', '/')} | {wall:.1f} | {peak:.0f} |",
              flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
