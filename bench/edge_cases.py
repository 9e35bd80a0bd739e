"""The edge cases of issue 14, each run as a user would: exit code, last stderr line, wall
time and peak memory (max RSS of the process started, by GNU time). Address space is
capped at 4 GiB and each case at 40 s, so a case that would hang or eat the machine shows.

    python bench/edge_cases.py [--only TEXT]
"""

from __future__ import annotations

import argparse
import os
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
CLI = [sys.executable, "-m", "fad_analysis.cli"]
RUNNER = [sys.executable, str(ROOT / "launch_fad.py")]
LIMIT_S = 40
NONEXISTENT = Path("/nonexistent")
# the line that carries the answer, by priority
KEYS = ("unstable_roots", "lowest stable rate", "% of the grid", "% stable", "finite", "wall",
        "STABLE")
MEMORY_CAP = 4 << 30


def cases(tmp: Path) -> list[tuple[str, list[str], str | None]]:

    alias = ("[&a [1,1,1,1,1,1,1,1,1], &b [*a,*a,*a,*a,*a,*a,*a,*a,*a], "
             "&c [*b,*b,*b,*b,*b,*b,*b,*b,*b], &d [*c,*c,*c,*c,*c,*c,*c,*c,*c], "
             "&e [*d,*d,*d,*d,*d,*d,*d,*d,*d], &f [*e,*e,*e,*e,*e,*e,*e,*e,*e], "
             "&g [*f,*f,*f,*f,*f,*f,*f,*f,*f]]")
    (tmp / "deep.yaml").write_text("KA: " + "[" * 5000 + "]" * 5000 + "\n")
    (tmp / "bomb.yaml").write_text("Kd: " + alias + "\n")
    (tmp / "big.yaml").write_text("".join(f"k{i}: {i}\n" for i in range(5_000_000 // 12)))
    (tmp / "file").write_text("x")

    return [
        ("--set KA=[[[...]]] (500 deep)", CLI + ["routh", "--set", "KA=" + "[" * 500 + "]" * 500],
         None),
        ("--set Kd=<alias bomb, 427 bytes>", CLI + ["routh", "--set", "Kd=" + alias], None),
        ("--params deep.yaml (5000 deep)", CLI + ["routh", "--params", str(tmp / "deep.yaml")],
         None),
        ("--params bomb.yaml", CLI + ["routh", "--params", str(tmp / "bomb.yaml")], None),
        ("--params big.yaml (5 MB)", CLI + ["routh", "--params", str(tmp / "big.yaml")], None),
        ("roots --d1 5 --d2 5 --json", CLI + ["roots", "--d1", "5", "--d2", "5", "--json"], None),
        ("chart --n1 1 --n2 1", CLI + ["chart", "--n1", "1", "--n2", "1"], None),
        ("sampled", CLI + ["sampled"], None),
        ("sampled --rate 1784", CLI + ["sampled", "--rate", "1784"], None),
        ("sampled --set pipeline=0 --set zoh_lead=0",
         CLI + ["sampled", "--set", "pipeline=0", "--set", "zoh_lead=0"], None),
        ("sampled --rate 1784 --set pipeline=0 --set zoh_lead=0",
         CLI + ["sampled", "--rate", "1784", "--set", "pipeline=0", "--set", "zoh_lead=0"], None),
        ("simulate --step 10", CLI + ["simulate", "--step", "10", "--json"], None),
        ("critical-delay --set KA=1e300", CLI + ["critical-delay", "--set", "KA=1e300"], None),
        ("critical-delay --set M=1e300", CLI + ["critical-delay", "--set", "M=1e300"], None),
        ("sweep --param M --from 1 --to 1e300 --num 3",
         CLI + ["sweep", "--param", "M", "--from", "1", "--to", "1e300", "--num", "3"], None),
        ("sampled --rate 1e9", CLI + ["sampled", "--rate", "1e9"], None),
        ("simulate --duration 86400", CLI + ["simulate", "--duration", "86400"], None),
        ("simulate --step 1e-9", CLI + ["simulate", "--step", "1e-9"], None),
        ("chart --d1-max 1e6", CLI + ["chart", "--d1-max", "1e6"], None),
        ("simulate --csv /nonexistent/x.csv",
         CLI + ["simulate", "--duration", "1", "--csv", "/nonexistent/x.csv"], None),
        ("simulate --plot x.notanimage",
         CLI + ["simulate", "--duration", "1", "--plot", str(tmp / "x.notanimage")], None),
        ("chart --plot x.bad", CLI + ["chart", "--n1", "20", "--n2", "20", "--plot",
                                      str(tmp / "x.bad")], None),
        ("figures --out <a folder under a file>", CLI + ["figures", "--out",
                                                          str(tmp / "file" / "f")], None),
        ("figures --out <existing file>", CLI + ["figures", "--out", str(tmp / "file")], None),
        ("sweep --plot /nonexistent/x.png",
         CLI + ["sweep", "--num", "3", "--plot", "/nonexistent/x.png"], None),
        ("launch_fad.py --series /nonexistent/x.npz",
         RUNNER + ["--duration", "1", "--no-analysis", "--series", "/nonexistent/x.npz"], None),
        ("launch_fad.py --set observers=3",
         RUNNER + ["--duration", "1", "--no-analysis", "--set", "observers=3"], None),
        ("launch_fad.py --bag ''", RUNNER + ["--duration", "1", "--no-analysis", "--bag", ""],
         None),
        ("fad-analysis bag B | head -1", None, "bag"),
        ("chart --json | head -c 100",
         ["bash", "-c", " ".join(CLI) + " chart --json | head -c 100"], None),
    ]


def run(argv, env, limit: float = LIMIT_S, cwd: Path = ROOT, keys: tuple[str, ...] = KEYS
        ) -> tuple[int | str, str, float, float]:
    """(exit code, the last line, wall s, peak MiB) of `argv` run in `cwd`, killed after
    `limit` s. Without stderr the line is the first that holds one of `keys` (the answer),
    else the last."""
    def cap():
        resource.setrlimit(resource.RLIMIT_AS, (MEMORY_CAP, MEMORY_CAP))
    start = time.monotonic()
    measured = tempfile.NamedTemporaryFile(suffix=".rss")
    argv = ["/usr/bin/time", "-q", "-f", "%M", "-o", measured.name, *argv]
    child = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                             text=True, env=env, cwd=cwd, preexec_fn=cap, start_new_session=True)
    try:
        stdout, stderr = child.communicate(timeout=limit)
        code: int | str = child.returncode
    except subprocess.TimeoutExpired:
        os.killpg(child.pid, 9)
        stdout, stderr = child.communicate()
        code = f"killed at {limit:g} s"
    wall = time.monotonic() - start
    text = Path(measured.name).read_text().split()
    peak = int(text[-1]) / 1024 if text and text[-1].isdigit() else float("nan")  # MiB
    lines = [x for x in stderr.splitlines() if x.strip()]
    if not lines:  # a result: the line that carries the answer
        lines = [x for x in stdout.splitlines() if x.strip()] or [""]
        lines = [next((x for k in keys for x in lines if k in x), lines[-1])]
    return code, (lines[-1] if lines else "")[:110], wall, peak


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--only", help="run the cases whose label contains this")
    args = parser.parse_args()
    env = {**os.environ, "ROS_DOMAIN_ID": str(100 + os.getpid() % 100),
           "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}
    rows = ["| case | exit | last stderr line (or the answer on stdout) | wall s | peak MiB |",
            "|---|---|---|---|---|"]
    with tempfile.TemporaryDirectory() as tmp:
        for label, argv, special in cases(Path(tmp)):
            if args.only and args.only not in label:
                continue
            if special == "bag":
                bag = Path(tmp) / "bag"
                subprocess.run(RUNNER + ["--duration", "1", "--no-analysis", "--bag", str(bag)],
                               env=env, cwd=ROOT, capture_output=True, timeout=120)
                argv = ["bash", "-c", f"{' '.join(CLI)} bag {bag} | head -1"]
            code, line, wall, peak = run(argv, env)
            if NONEXISTENT.exists():  # a case made a folder it was not asked to
                shutil.rmtree(NONEXISTENT)
                line = f"(created {NONEXISTENT}/) {line}"
            rows.append(f"| `{label}` | {code} | {line.replace('|', '/')} | {wall:.1f} | "
                        f"{peak:.0f} |")
            print(rows[-1], flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
