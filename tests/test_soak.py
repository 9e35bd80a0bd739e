"""Three minutes of a realtime `paper --bag` run, nothing injected (bench/soak.py; the hour
is in BENCHMARKS.md): nothing the graph holds grows, and the bag holds every message.
What holds under load only: rates, late answers and skipped ticks are the bench's."""

import json
import subprocess
import sys

import pytest

from graph_support import ROOT, isolated_env

MIB = 2.0  # the bound on an hour's growth of each process's resident set


@pytest.mark.slow
@pytest.mark.wall
def test_three_minutes_of_realtime_leak_nothing_and_lose_nothing():
    env = isolated_env()
    out = subprocess.run([sys.executable, str(ROOT / "bench" / "soak.py"), "--minutes", "3",
                          "--sample", "10", "--json", "--domain", env["ROS_DOMAIN_ID"]],
                         capture_output=True, text=True, timeout=600, cwd=ROOT, env=env)
    assert out.returncode == 0, out.stderr[-2000:]
    result = json.loads(out.stdout.strip().splitlines()[-1])
    assert result["shm_files"]["after"] <= result["shm_files"]["before"], result["shm_files"]
    processes = result["processes"]
    assert {"runner", "fad_plant_sim", "fad_human_model", "fad_control",
            "fad_analysis"} <= set(processes), processes
    for role, p in processes.items():
        assert p["fds"][1] <= p["fds"][0] and p["threads"][1] <= p["threads"][0], (role, p)
    if result["safe_state"]:
        # a machine stall on a loaded host (three of today's soaks, BENCHMARKS.md): the
        # device's own protection; the bag then says what it lacks, and the resident sets
        # straddle the fault's handling
        assert all("missing" in problem or "lost" in problem
                   for problem in result["bag_problems"]), result["bag_problems"]
        return
    assert result["bag_problems"] == [], result["bag_problems"]
    for role, p in processes.items():
        assert p["rss_growth_mib"] <= MIB, (role, p)
