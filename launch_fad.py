#!/usr/bin/env python3
"""Run the FAD node graph: human, plant and controller nodes, then print a short summary.

    python launch_fad.py --scenario paper --duration 10 --mode lockstep
    python launch_fad.py --scenario fig4_p3 --set KA=150 --series out.npz
    python launch_fad.py --mode realtime --duration 5 --compose

Every node is its own process (or, with --compose, all share one process and executor,
still talking only through topics). All get the same parameters. The graph runs in the ROS
domain of the environment (ROS_DOMAIN_ID); discovery stays on this host unless
ROS_AUTOMATIC_DISCOVERY_RANGE says otherwise. Exit codes: 0 done, 1 a node failed (named),
2 bad input, 130 interrupted. The runner itself is the package fad_runner.
"""

import sys

try:
    from fad_runner.main import entry
except KeyboardInterrupt:  # Ctrl-C while starting up: one line, as at any other moment
    sys.stderr.write("launch_fad.py: interrupted\n")
    sys.exit(130)

if __name__ == "__main__":
    sys.exit(entry())
