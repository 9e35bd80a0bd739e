"""`fad-analysis`: the stability analysis of the human-FAD loop from the command line.

Every subcommand takes `--set KEY=VALUE` (the paper's symbols) and `--params FILE`; the
defaults are the paper's values. `--json` prints one JSON document and nothing else.
Bad input, output paths that cannot be written and work beyond the stated limits exit with
code 2 and one line on stderr naming the problem, before any work; a numerical failure
exits 1 with one line naming the inputs; Ctrl-C exits 130; a closed stdout ends quietly.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path
from typing import Any, Callable

try:
    import numpy as np

    from fad_analysis.cli_arguments import Parser, UsageError, bounded, positive, ruled
    from fad_analysis.cli_bags import cmd_bag, cmd_play, cmd_report
    from fad_analysis.cli_identify import cmd_identify
    from fad_analysis.outputs import OutputError, check_file, check_folder, quiet_on_closed_pipe
    from fad_analysis.theory.budget import BeyondBudget
    from fad_msgs_py.params import SCHEMA, ParamError, defaults, resolve, shown
except KeyboardInterrupt:  # Ctrl-C while starting up: one line, as at any other moment
    sys.stderr.write("fad-analysis: interrupted\n")
    sys.exit(130)

__all__ = ["main"]

_delay = ruled("d1")


def _common(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                        help="override a parameter (repeatable)")
    parser.add_argument("--params", action="append", default=[], metavar="FILE",
                        help="YAML parameter file (flat, or a ROS params file)")
    parser.add_argument("--json", action="store_true", help="print JSON only")


MAX_SIMULATE_STEPS = 600_000  # RK4 steps of `simulate`: one answer, not a wait
MAX_RATE_SEARCHED = 2e6  # Hz: the highest `sampled --max-rate`
MIN_CHART_GRID = 20  # points per axis below which a chart cannot show the curves
MAX_COUNT = 2000  # --num, --n1, --n2, --count
MAX_REPLAY_RATE = 1000.0  # fastest `play --rate`, times the recorded pace
DEFAULT_SIMULATE_STEP = 1e-4  # s
SWEEP_ROWS_SHOWN = 15  # `sweep`'s text: about this many rows (JSON: every value)


def _progress(enabled: bool, label: str) -> Callable[[int, int], None] | None:
    if not enabled:
        return None

    def report(done: int, total: int) -> None:
        sys.stderr.write(f"\r{label}: {done}/{total}")
        if done == total:
            sys.stderr.write("\n")
        sys.stderr.flush()
    return report


def _number(x: float | None) -> float | None:
    return None if x is None or not math.isfinite(x) else float(x)


# --- subcommands: each returns (json document, plain report) ---------------------------------

def cmd_routh(p, args):
    from fad_analysis.theory.characteristic import zero_delay_coefficients
    from fad_analysis.theory.routh import routh
    result = routh(zero_delay_coefficients(p))
    eig = np.roots(result.coefficients)
    doc = {"stable": result.stable, "coefficients": result.coefficients,
           "first_column": result.first_column,
           "eigenvalue_check": bool(np.all(eig.real < 0)) == result.stable}
    text = ["Zero delay, P(s) = " + " + ".join(
        f"{c:.6g} s^{len(result.coefficients) - 1 - i}" for i, c in enumerate(result.coefficients)),
        "Routh first column: " + ", ".join(f"{c:.6g}" for c in result.first_column),
        f"Verdict: {'STABLE' if result.stable else 'UNSTABLE'} (roots: "
        + ", ".join(f"{r:.4g}" for r in eig) + ")"]
    return doc, "\n".join(text)


def cmd_critical_delay(p, args):
    from fad_analysis.theory.equal_delay import equal_delay
    result = equal_delay(p, max_delay=args.max_delay)
    sweep, critical = result.sweep, result.critical
    doc: dict[str, Any] = {
        "stable_at_zero_delay": result.stable_at_zero_delay,
        "d_c": _number(sweep.critical_delay),
        "omega_c": critical.omega if critical else None,
        "T": critical.T if critical else None,
        "crossing_delays": [c.delay for c in sweep.crossings],
        "crossings": [vars(c) for c in sweep.crossings],
        "intervals": [{"from": a, "to": b, "unstable_roots": n} for a, b, n in sweep.intervals],
        "rekasius": [{"T": r.T, "omega": r.omega, "real_omega": r.real_omega}
                     for r in result.rekasius],
    }
    if not result.stable_at_zero_delay:
        doc["message"] = "unstable at zero delay: d_c = 0"
        text = "Unstable at zero delay (d_c = 0)."
    elif critical is None and sweep.beyond is None:
        doc["message"] = "no imaginary-axis crossing: stable for every equal delay"
        text = "Stable for every equal delay d1 = d2 = d (no crossing): d_c does not exist."
    elif critical is None:  # the first crossing lies past the range searched
        critical = sweep.beyond
        doc.update(d_c=critical.delay, omega_c=critical.omega, T=critical.T,
                   d_c_beyond_max_delay=True,
                   message=f"no crossing below --max-delay {args.max_delay:g} s; the first "
                   "is past it")
        text = (f"Critical equal delay d_c = {critical.delay:.6g} s at w = "
                f"{critical.omega:.6g} rad/s (Rekasius T = {critical.T:.6g}), beyond "
                f"--max-delay {args.max_delay:g} s: stable on all of the range searched; "
                "the crossings and intervals below stop at it")
    else:
        text = (f"Critical equal delay d_c = {critical.delay:.6g} s at w = {critical.omega:.6g} "
                f"rad/s (Rekasius T = {critical.T:.6g})")
    lines = [text]
    for a, b, n in sweep.intervals:
        lines.append(f"  {a:8.5f} s .. {b:8.5f} s : {n} unstable roots")
    for r in result.rekasius:
        lines.append(f"  Rekasius root T = {r.T:.6g}: "
                     + (f"w = {r.omega:.6g} rad/s" if r.real_omega else "w imaginary (discarded)"))
    return doc, "\n".join(lines)


def cmd_roots(p, args):
    from fad_analysis.theory.spectrum import rightmost_roots
    d1 = p["d1"] if args.d1 is None else args.d1
    d2 = p["d2"] if args.d2 is None else args.d2
    spec = rightmost_roots(p, d1, d2, count=args.count)
    doc = {"d1": d1, "d2": d2, "stable": spec.stable,
           "spectral_abscissa": spec.spectral_abscissa,
           "unstable_roots": spec.unstable_count(), "resolved": spec.resolved,
           "collocation_order": spec.nodes,
           "rightmost": [{"re": float(r.real), "im": float(r.imag)} for r in spec.roots]}
    lines = [f"Rightmost roots at d1 = {d1:g} s, d2 = {d2:g} s:"]
    lines += [f"  {r.real:+.6f} {'+-' if r.imag else '  '} {abs(r.imag):.6f}j"
              for r in spec.roots]
    lines.append(f"Spectral abscissa {spec.spectral_abscissa:+.6f} 1/s: "
                 f"{'STABLE' if spec.stable else 'UNSTABLE'}, {spec.unstable_count()} roots "
                 "in Re s > 0 (argument principle)")
    if not spec.resolved:
        doc["note"] = ("the spectral method did not resolve every unstable root at "
                       f"collocation order {spec.nodes}, or a root sits on the imaginary "
                       "axis: the list above may miss roots")
        lines.append("Note: " + doc["note"])
    return doc, "\n".join(lines)


def cmd_sampled(p, args):
    from fad_analysis.theory import sampled
    from fad_analysis.theory.spectrum import rightmost_roots
    rate = p["rate"] if args.rate is None else args.rate
    d1 = p["d1"] if args.d1 is None else args.d1
    d2 = p["d2"] if args.d2 is None else args.d2
    result = sampled.sampled_stability(p, rate, d1, d2)
    late = sampled.sampled_stability(p, rate, d1, d2, latency=p["pipeline"] + 1)
    continuous = rightmost_roots(p, d1, d2)
    doc: dict[str, Any] = {
        "rate": rate, "d1": d1, "d2": d2, "pipeline": p["pipeline"], "stable": result.stable,
        "spectral_radius": result.spectral_radius, "growth_rate": result.growth_rate,
        "dominant_frequency_hz": _number(result.dominant_frequency_hz),
        "one_tick_late": {"stable": late.stable, "growth_rate": late.growth_rate},
        "continuous": {"stable": continuous.stable,
                       "spectral_abscissa": continuous.spectral_abscissa},
    }
    # asked for only: the search checks hundreds of rates (minutes for some operators)
    if args.min_rate or args.max_rate is not None:
        highest = sampled.DEFAULT_HIGHEST_RATE if args.max_rate is None else args.max_rate
        doc["min_stable_rate_hz"] = sampled.min_stable_rate(p, d1, d2, highest=highest)
        doc["min_stable_rate_note"] = sampled.describe_min_rate(doc["min_stable_rate_hz"],
                                                                highest)
    if args.max_gain:
        from fad_analysis.theory import gain_bands
        bands = gain_bands.gain_bands(p, rate, d1, d2)
        doc["stable_KA_bands"] = [list(band) for band in bands]
        doc["stable_KA_searched"] = [gain_bands.LOWEST_GAIN, gain_bands.HIGHEST_GAIN]
        doc["max_stable_KA"] = bands[-1][1] if bands else None
        doc["stable_KA_note"] = gain_bands.describe_bands(bands)
    if args.critical_delay:
        doc["sampled_critical_delay"] = sampled.sampled_critical_delay(p, rate)
    scheme = "pipelined" if p["pipeline"] else "same-tick"
    lines = [f"Sampled loop ({scheme}) at {rate:g} Hz, d1 = {d1:g} s, d2 = {d2:g} s: "
             f"{'STABLE' if result.stable else 'UNSTABLE'}"]
    if result.spectral_radius is not None:
        lines.append(f"  spectral radius {result.spectral_radius:.9f}, growth "
                     f"{result.growth_rate:+.4f} 1/s at {result.dominant_frequency_hz:.3f} Hz")
    lines.append("  with every answer a tick later, for good: "
                 + ("STABLE" if late.stable else "UNSTABLE")
                 + ("" if late.growth_rate is None else f" ({late.growth_rate:+.4f} 1/s)"))
    lines.append(f"  continuous loop: spectral abscissa {continuous.spectral_abscissa:+.4f} 1/s"
                 f" ({'stable' if continuous.stable else 'unstable'})")
    lines.append("  lowest stable rate: " + doc.get(
        "min_stable_rate_note", "not searched (--min-rate searches it; it can take minutes)"))
    for key, label in (("stable_KA_note", "stable K_A"),
                       ("max_stable_KA", "largest stable K_A"),
                       ("sampled_critical_delay", "sampled critical equal delay")):
        if key in doc:
            value = doc[key]
            lines.append(f"  {label}: {f'{value:.6g}' if isinstance(value, float) else value}")
    return doc, "\n".join(lines)


def cmd_sweep(p, args):
    from fad_analysis.theory.equal_delay import critical_delays
    from fad_msgs_py.params import validate_one
    values = np.linspace(args.start, args.stop, args.num)
    for end in (args.start, args.stop):
        validate_one(args.param, end)
    report = _progress(not args.json and sys.stderr.isatty(), f"sweep {args.param}")
    rows = []
    for i, value in enumerate(values):
        rows.append(critical_delays({**p, args.param: float(value)}))
        if report:
            report(i + 1, len(values))
    curves = {key: [r[key] for r in rows] for key in ("d_c", "d1_c", "d2_c")}
    doc: dict[str, Any] = {"param": args.param, "values": values.tolist(), **curves}
    if args.plot:
        from fad_analysis.figures import plot_sweep
        doc["plot"] = str(plot_sweep(values, curves, args.param, args.plot))
    lines = [f"{args.param:>10} {'d_c':>10} {'d1_c':>10} {'d2_c':>10}"]
    step = max(1, len(values) // SWEEP_ROWS_SHOWN)
    shown = sorted(set(range(0, len(values), step)) | {len(values) - 1})  # both ends
    for value, row in ((values[i], rows[i]) for i in shown):
        lines.append(f"{value:10.4g} " + " ".join(
            f"{row[k]:10.5f}" if row[k] is not None else f"{'none':>10}"
            for k in ("d_c", "d1_c", "d2_c")))
    if len(shown) < len(values):
        lines.append(f"({len(shown)} of the {len(values)} values shown, every {step}th and "
                     "the last; --json or --plot for all)")
    return doc, "\n".join(lines)


def cmd_chart(p, args):
    from fad_analysis.theory.independent import stability_chart, unstable_at
    from fad_analysis.theory.paper import FIG4_POINTS
    report = _progress(not args.json and sys.stderr.isatty(), "chart rows")
    chart = stability_chart(p, args.d1_max, args.d2_max, args.n1, args.n2, report)
    points = {name: {"d1": d1, "d2": d2, "unstable_roots": unstable_at(p, d1, d2)}
              for name, (d1, d2) in FIG4_POINTS.items()
              if d1 <= args.d1_max and d2 <= args.d2_max}  # at the point, not the nearest cell
    doc: dict[str, Any] = {"d1": chart.d1.tolist(), "d2": chart.d2.tolist(),
                           "unstable": chart.unstable.tolist(),
                           "stable_fraction": float(chart.stable.mean()), "points": points}
    if args.plot:
        from fad_analysis.figures import plot_chart
        doc["plot"] = str(plot_chart(p, args.d1_max, args.d2_max, args.plot, chart=chart))
    lines = [f"Stability chart {args.n1} x {args.n2} on d1 <= {args.d1_max} s, "
             f"d2 <= {args.d2_max} s: {100 * chart.stable.mean():.1f}% of the grid points "
             f"stable (spacing {chart.d1[1] - chart.d1[0]:.3g} s x "
             f"{chart.d2[1] - chart.d2[0]:.3g} s)"]
    lines += [f"  {k} (d1 = {v['d1']}, d2 = {v['d2']}): {v['unstable_roots']} unstable roots"
              for k, v in points.items()]
    return doc, "\n".join(lines)


def cmd_simulate(p, args):
    from fad_analysis.theory.simulate import simulate
    from fad_core.trajectory import steady_force
    step = simulate_step(args)
    run = simulate(p, args.duration, step)
    finite = bool(np.all(np.isfinite(run.x)))
    tail = run.t >= run.t[-1] - min(1.0, run.t[-1] / 4)
    doc: dict[str, Any] = {
        "step": step, "duration": float(run.t[-1]), "finite": finite,
        "final_y_e": _number(float(run.y_e[-1])),
        "max_abs_y_e": _number(float(np.max(np.abs(run.y_e)))),
        "steady_force": _number(float(np.mean(run.force_sensor[tail]))),
        "expected_steady_force": steady_force(p, p["lift_height"]),
        "tail_force_peak_to_peak": _number(float(np.ptp(run.force_sensor[tail]))),
    }
    if args.csv:
        data = np.column_stack([run.t, run.x, run.force_sensor, run.motor_force])
        np.savetxt(args.csv, data, delimiter=",", comments="",
                   header="t,theta_h,omega_h,y_e,v_e,F_e,F_A")
        doc["csv"] = str(args.csv)
    if args.plot:
        from fad_analysis.figures import plot_time_series
        doc["plot"] = str(plot_time_series(run, p, args.plot))
    text = (f"Continuous simulation, RK4 step {step:g} s, {doc['duration']:g} s: "
            f"final y_e = {doc['final_y_e']} m, steady F_e = {doc['steady_force']} N "
            f"(expected {doc['expected_steady_force']:.4f} N), tail F_e peak-to-peak "
            f"{doc['tail_force_peak_to_peak']} N")
    return doc, text


def simulate_step(args) -> float:
    return 1e-3 if args.method == "rk4-1ms" else (args.step or DEFAULT_SIMULATE_STEP)


def cmd_figures(p, args):
    from fad_analysis import figures
    from fad_analysis.theory.equal_delay import critical_delays
    out = Path(args.out)
    gains = np.linspace(50, 200, 151)
    rows = [critical_delays({**p, "KA": float(g)}) for g in gains]
    paths = [
        figures.plot_sweep(gains, {"d_c": [r["d_c"] for r in rows]}, "$K_A$", out / "fig2.png"),
        figures.plot_crossing_curves(p, 0.8, 0.45, out / "fig3a.png"),
        figures.plot_boundaries_vs_gain(p, np.linspace(50, 200, 7), 0.8, 0.45,
                                        out / "fig3b.png"),
        figures.plot_chart(p, 0.8, 0.45, out / "chart.png"),
    ]
    doc = {"figures": [str(x) for x in paths]}
    return doc, "Wrote " + ", ".join(doc["figures"])


def _build_parser() -> Parser:
    from fad_analysis.theory.sampled import DEFAULT_HIGHEST_RATE
    parser = Parser(prog="fad-analysis", description=__doc__.split("\n")[0])
    sub = parser.add_subparsers(dest="command", required=True, parser_class=Parser)
    p = sub.add_parser("routh", help="Routh-Hurwitz at zero delay")
    p.set_defaults(run=cmd_routh)
    p = sub.add_parser("critical-delay", help="equal-delay crossings and d_c")
    p.add_argument("--max-delay", type=_delay, default=2.0)
    p.set_defaults(run=cmd_critical_delay)
    p = sub.add_parser("roots", help="rightmost characteristic roots at (d1, d2)")
    p.add_argument("--d1", type=_delay)
    p.add_argument("--d2", type=_delay)
    p.add_argument("--count", type=int, default=6)
    p.set_defaults(run=cmd_roots)
    p = sub.add_parser("sampled", help="stability of the loop as the node graph samples it")
    p.add_argument("--rate", type=ruled("rate"))
    p.add_argument("--d1", type=_delay)
    p.add_argument("--d2", type=_delay)
    p.add_argument("--min-rate", action="store_true",
                   help="also the lowest stable rate (a search of hundreds of rates: seconds "
                   "to minutes)")
    p.add_argument("--max-rate", type=bounded(10.0, MAX_RATE_SEARCHED),
                   help=f"highest rate --min-rate searches (default "
                   f"{DEFAULT_HIGHEST_RATE:g} Hz; implies --min-rate)")
    p.add_argument("--max-gain", action="store_true",
                   help="also the stable bands of K_A (from 1 to 1e6) and the largest stable")
    p.add_argument("--critical-delay", action="store_true",
                   help="also the sampled loop's critical equal delay")
    p.set_defaults(run=cmd_sampled)
    p = sub.add_parser("sweep", help="critical delays against one parameter")
    p.add_argument("--param", default="KA")
    p.add_argument("--from", dest="start", type=float, default=50.0)
    p.add_argument("--to", dest="stop", type=float, default=200.0)
    p.add_argument("--num", type=int, default=151)
    p.add_argument("--plot", metavar="FILE")
    p.set_defaults(run=cmd_sweep)
    p = sub.add_parser("chart", help="stability chart in the (d1, d2) plane")
    p.add_argument("--d1-max", type=_delay, default=0.8)
    p.add_argument("--d2-max", type=_delay, default=0.45)
    p.add_argument("--n1", type=int, default=100)
    p.add_argument("--n2", type=int, default=100)
    p.add_argument("--plot", metavar="FILE")
    p.set_defaults(run=cmd_chart)
    p = sub.add_parser("simulate", help="continuous reference simulation of the delay loop")
    p.add_argument("--duration", type=ruled("duration"))
    p.add_argument("--step", type=positive, help="RK4 step, s (default 1e-4; rk4-1ms: 1 ms)")
    p.add_argument("--method", choices=("rk4", "rk4-1ms"), default="rk4",
                   help="rk4-1ms: the paper's RK4 at 1 ms")
    p.add_argument("--csv", metavar="FILE")
    p.add_argument("--plot", metavar="FILE")
    p.set_defaults(run=cmd_simulate)
    p = sub.add_parser("bag", help="analyse a recorded run (rosbag2 MCAP folder or .mcap)")
    p.add_argument("path")
    p.add_argument("--report", metavar="FILE.md")
    p.add_argument("--plots", metavar="DIR")
    p.set_defaults(run=cmd_bag)
    p = sub.add_parser("report", help="a recorded run on one self-contained HTML page")
    p.add_argument("path")
    p.add_argument("--output", metavar="FILE.html",
                   help="where the page goes (default: the bag's name + .html, here)")
    p.set_defaults(run=cmd_report)
    p = sub.add_parser("play", help="replay a recorded bag onto its topics")
    p.add_argument("path")
    p.add_argument("--rate", type=bounded(0.0, MAX_REPLAY_RATE, above=True), default=1.0,
                   metavar="FACTOR",
                   help="times the recorded pace (log time: sim time for lockstep bags)")
    p.add_argument("--topics", nargs="+", metavar="TOPIC", help="only these topics")
    p.add_argument("--wait-for-readers", action="store_true",
                   help="start once every topic played has a reader (30 s at most) and "
                   "it has had time to match (docs/recording.md says how long)")
    p.add_argument("--start-offset", type=bounded(0.0, 86400.0), default=0.0, metavar="S",
                   help="skip the first S seconds of log time")
    p.add_argument("--loop", action="store_true", help="play again until Ctrl-C")
    p.add_argument("--remap", action="append", default=[], metavar="/FROM:=/TO",
                   help="publish a topic under another name (repeatable)")
    p.add_argument("--clock", type=bounded(0.0, 10000.0), default=0.0, metavar="HZ",
                   help="also publish /clock at HZ from the bag's log time")
    p.set_defaults(run=cmd_play)
    p = sub.add_parser("identify", help="the operator's reflexes and margins from a "
                       "recorded perturbation run (the `identify` scenario)")
    p.add_argument("path", nargs="?")
    p.add_argument("--design", action="store_true",
                   help="no bag: the bound a planned experiment (the identify scenario with "
                   "--set/--params) puts on a prior operator's parameters and margins")
    p.add_argument("--fix", action="append", default=[], metavar="NAME=VALUE",
                   help="hold an arm parameter (J, B, K, Gp, Gv, d1, d2) at a known value")
    p.add_argument("--KA", type=ruled("KA"), help="margins at this K_A (default: the run's)")
    p.add_argument("--plot", metavar="FILE.png", help="FRF, coherence and residuals")
    p.set_defaults(run=cmd_identify)
    p = sub.add_parser("figures", help="Figs. 2, 3a, 3b and the stability chart as PNG")
    p.add_argument("--out", default="figures")
    p.set_defaults(run=cmd_figures)
    for action in sub.choices.values():
        _common(action)
    return parser


def _check_sizes(args) -> None:
    """Counts, each with one rule and one wording; what sweep can sweep."""
    for name in ("num", "n1", "n2", "count"):
        value = getattr(args, name, None)
        least = MIN_CHART_GRID if name in ("n1", "n2") else 1
        if value is not None and not least <= value <= MAX_COUNT:
            coarse = name in ("n1", "n2") and value < least
            why = " (a coarser grid cannot show the crossing curves)" if coarse else ""
            raise UsageError(f"fad-analysis {args.command}: --{name} must be between {least} "
                             f"and {MAX_COUNT} (got {value}){why}")
    if args.command == "sweep" and args.param in SCHEMA and \
            SCHEMA[args.param].kind not in (int, float):
        raise UsageError(f"fad-analysis sweep: --param {args.param} is not a number "
                         f"({SCHEMA[args.param].rule()}): sweep takes a numeric parameter")


OUTPUT_OPTIONS = ("csv", "plot", "report", "plots", "out", "output")
#: Commands that read a bag: its parameters are the recorded ones.
BAG_COMMANDS = ("bag", "play", "report")


def _check_outputs(args) -> None:
    """Every output path, before any work (OutputError)."""
    prefix = f"fad-analysis {args.command}:"
    try:
        if getattr(args, "csv", None) is not None:
            check_file(args.csv, "--csv")
        if getattr(args, "plot", None) is not None:
            check_file(args.plot, "--plot", plot=True)
        if getattr(args, "report", None) is not None:
            check_file(args.report, "--report")
        if args.command == "report":
            if args.output is None:
                args.output = f"{Path(args.path).stem or 'run'}.html"
            if Path(args.output).suffix.lower() not in (".html", ".htm"):
                raise OutputError(f"--output {args.output}: a page is an .html file")
            check_file(args.output, "--output")
        for option in ("plots", "out"):
            if getattr(args, option, None) is not None:
                check_folder(getattr(args, option), f"--{option}")
    except OutputError as exc:
        raise UsageError(f"{prefix} {exc}") from None


def _check_work(params: dict, args) -> None:
    """Refuse up front what would need more than the stated budget."""
    if args.command == "simulate":
        from fad_analysis.theory.simulate import rk4_step_limit
        if args.method == "rk4-1ms" and args.step is not None:
            raise UsageError("fad-analysis simulate: --step does not apply to --method "
                             "rk4-1ms, whose step is the paper's 1 ms")
        step = simulate_step(args)
        duration = params["duration"] if args.duration is None else args.duration
        steps = duration / step
        if steps > MAX_SIMULATE_STEPS:
            raise UsageError(f"fad-analysis simulate: {duration:g} s at a step of {step:g} s "
                              f"is {steps:.3g} steps; the limit is {MAX_SIMULATE_STEPS:,}: "
                              "shorten --duration or lengthen --step")
        limit = rk4_step_limit(params)
        if step > limit:
            raise UsageError(f"fad-analysis simulate: a step of {step:g} s is beyond RK4's "
                              f"stability limit for this loop ({limit:.3g} s, from its "
                              "fastest mode): the answer would be numerical noise")


def _changed(params: dict) -> str:
    """The inputs that differ from the defaults, for a numerical failure's message."""
    base = defaults()
    changed = [f"{k}={shown(v, 20)}" for k, v in params.items() if base.get(k) != v]
    return ", ".join(changed) if changed else "the paper's parameters"


def _print(text: str) -> int:
    """Print the answer; a reader that closed the pipe (`| head`) ends it quietly, with
    128 + SIGPIPE, what a shell reports for a Unix tool cut off so."""
    return 0 if quiet_on_closed_pipe(lambda: print(text)) else 141


def main(argv: list[str] | None = None) -> int:
    try:
        args = _build_parser().parse_args(argv)
        _check_sizes(args)
        if args.command in BAG_COMMANDS and (args.set or args.params):
            raise UsageError(f"fad-analysis {args.command}: --set and --params do not apply: "
                             "a bag's parameters are the ones it was recorded with")
        params = resolve(args.params, args.set)
        _check_outputs(args)
        _check_work(params, args)
        try:
            with np.errstate(all="ignore"):  # overflow far from the roots is expected
                doc, text = args.run(params, args)
        except BeyondBudget as exc:
            print(f"fad-analysis {args.command}: {exc} (with {_changed(params)})",
                  file=sys.stderr)
            return 2
        except OSError as exc:  # the paths were checked; a full disk can still refuse
            given = [str(getattr(args, k)) for k in OUTPUT_OPTIONS
                     if getattr(args, k, None) is not None]
            print(f"fad-analysis {args.command}: could not write "
                  f"{exc.filename or ', '.join(given) or 'its output'}: "
                  f"{exc.strerror or exc}", file=sys.stderr)
            return 1
        except (ArithmeticError, np.linalg.LinAlgError, MemoryError) as exc:
            print(f"fad-analysis {args.command}: numerical failure ({type(exc).__name__}: "
                  f"{str(exc).splitlines()[0] if str(exc) else 'no detail'}) with "
                  f"{_changed(params)}", file=sys.stderr)
            return 1
    except (UsageError, ParamError) as exc:
        print(str(exc).splitlines()[0] if str(exc) else "fad-analysis: bad input", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("fad-analysis: interrupted", file=sys.stderr)
        return 130
    return _print(json.dumps(doc) if args.json else text)


if __name__ == "__main__":
    sys.exit(main())
