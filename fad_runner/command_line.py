"""The runner's command line: options, the parameters they resolve to, the outputs."""

from __future__ import annotations

import argparse
from pathlib import Path

from fad_analysis.outputs import OutputError, check_file, check_folder
from fad_msgs_py.params import ParamError, defaults, resolve, validate
from fad_msgs_py.scenarios import load_scenario, scenario_names
from fad_runner.processes import NODE_MODULES

DESCRIPTION = ("Run the FAD node graph: human, plant and controller nodes, then print a short "
               "summary.")


class _Parser(argparse.ArgumentParser):
    def error(self, message):
        raise ParamError(f"launch_fad.py: {message}")


def parse_args(argv):
    parser = _Parser(prog="launch_fad.py", description=DESCRIPTION)
    parser.add_argument("--scenario", default="paper",
                        help="one of: " + ", ".join(scenario_names()))
    parser.add_argument("--duration", type=float, help="seconds of simulated (lockstep) or "
                        "wall (realtime) time")
    parser.add_argument("--mode", choices=("lockstep", "realtime"))
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    parser.add_argument("--params", action="append", default=[], metavar="FILE")
    parser.add_argument("--bag", metavar="PATH", help="record the run as a rosbag2 MCAP bag "
                        "(a new folder) with the analysis node, which also reports margins")
    parser.add_argument("--compose", action="store_true",
                        help="all nodes in one process on one executor")
    parser.add_argument("--single-threaded-executor", action="store_true",
                        help="spin with SingleThreadedExecutor instead of the EventsExecutor")
    parser.add_argument("--series", metavar="FILE.npz", help="save every recorded sample")
    parser.add_argument("--logs", metavar="DIR", help="keep each node's log as DIR/ROLE.log "
                        "(by default they go to a temporary folder, removed at the end)")
    parser.add_argument("--external", action="append", default=[], choices=tuple(NODE_MODULES),
                        metavar="ROLE", help="do not start this node (human, plant or "
                        "controller): it runs on another host, started there with the "
                        "parameter file this run writes to the --logs folder")
    parser.add_argument("--json", action="store_true", help="print the summary as JSON")
    parser.add_argument("--no-analysis", action="store_true",
                        help="skip the stability prediction printed before the run")
    parser.add_argument("--composed-child", action="store_true", help=argparse.SUPPRESS)
    return parser.parse_known_args(argv)


#: Set by the runner for each run, from its options; what a file or --set says of them must
#: agree (a `ros2 param dump` of a node of a run like this one does).
RUNNERS_OWN = {"observers": "its observer, unless the bag makes the summary, and the recorder",
               "recorders": "1 with --bag", "bag_path": "--bag's folder"}


def resolve_params(args) -> dict:
    params = resolve(args.params, args.set, load_scenario(args.scenario))
    given = {name: params[name] for name in RUNNERS_OWN}
    if args.duration is not None:
        params["duration"] = args.duration
    if args.mode is not None:
        params["mode"] = args.mode
    # the runner's observer (unless the recorder's bag makes its summary), the recorder
    params["observers"] = (0 if summary_from_bag(args, params) else 1) + (1 if args.bag else 0)
    params["recorders"] = 1 if args.bag else 0
    params["bag_path"] = str(Path(args.bag).resolve()) if args.bag else ""
    for name, value in given.items():
        if value != defaults()[name] and value != params[name]:
            raise ParamError(
                f"launch_fad.py: '{name}' is the runner's to set ({RUNNERS_OWN[name]}: "
                f"{params[name]!r} for this run), and a --set or --params value says "
                f"{value!r}; drop it, or run as the run it came from did")
    if params["track_every"] > 0 and not args.bag:
        raise ParamError("launch_fad.py: 'track_every' needs --bag BAG: the operator is "
                         "tracked by the analysis node, which runs with the recorder")
    if params["governor"] and not (params["track_every"] > 0 and params["perturb_rms"] > 0):
        raise ParamError("launch_fad.py: 'governor' needs track_every > 0 and perturb_rms > 0 "
                         "(and --bag): it decides from the live operator estimate, which "
                         "the perturbation makes")
    return {**params, **validate(params)}


def summary_from_bag(args, params: dict) -> bool:
    """Whether the summary is made from the bag: a realtime run with --bag and no --series.
    Its observer then reads only the plant's state, for when the run starts (and so ends):
    every reader of a topic costs its writer a delivery per tick, and the recorder reads
    the same. A lockstep run's observer reads every topic: it says which node a stall is
    waiting for."""
    return bool(args.bag) and params["mode"] == "realtime" and not args.series


def check_outputs(args) -> None:
    """Every output path before the run (ParamError): a run never ends in a failed save."""
    try:
        if args.bag is not None:
            check_folder(args.bag, "--bag")
            if Path(args.bag).exists():
                raise OutputError(f"--bag {args.bag} exists already; pick a new path")
        if args.series is not None:
            check_file(args.series, "--series")
        if args.logs is not None:
            check_folder(args.logs, "--logs")
    except OutputError as exc:
        raise ParamError(f"launch_fad.py: {exc}") from None


def make_folder(path: str) -> None:
    try:
        Path(path).mkdir(exist_ok=True)  # only the folder asked for: its parent exists
    except OSError as exc:
        raise ParamError(f"launch_fad.py: --logs {path}: {exc.strerror or exc}") from None
