"""`fad-analysis bag` and `fad-analysis play`: a recorded run's report, and its replay."""

from __future__ import annotations

import sys
from pathlib import Path

from fad_analysis.cli_arguments import UsageError

__all__ = ["cmd_bag", "cmd_play", "cmd_report"]


def cmd_bag(p, args):
    from fad_analysis.bag.report import BagError, analyse, markdown_report, read_bag
    try:
        report = analyse(args.path)
    except BagError as exc:
        raise UsageError(f"fad-analysis bag: {exc}") from None
    if args.report:
        Path(args.report).write_text(markdown_report(report))
        report["report"] = args.report
    if args.plots:
        from fad_analysis.figures import plot_bag
        report["plots"] = [str(x) for x in plot_bag(read_bag(args.path), args.plots)]
    counts = ", ".join(f"{t}: {n}" for t, n in report["topics"].items())
    lines = [f"Bag {args.path} ({', '.join(report['files'])}): {counts}"]
    if report["steady_force"] is not None:
        lines.append(f"  human force {report['steady_force']:.4f} N (expected "
                     f"{report['effort']['expected_N']:.4f} N), final y_e "
                     f"{report['lift']['final_y_e']:.4f} m")
    lines.append("  " + report["verdict"]["summary"])
    for change in report.get("governor", []):
        to = "the safe state" if change["KA"] is None else f"K_A {change['KA']:.4g}"
        lines.append(f"  governor at {change['t_s']:.3f} s: K_A {change['KA_from']:.4g} -> "
                     f"{to}: {change['reason']}")
    lines += [f"  problem: {x}" for x in report["problems"]]
    return report, "\n".join(lines)


def cmd_report(p, args):
    from fad_analysis.run_page import run_page
    from fad_analysis.bag.report import BagError
    try:
        page, doc = run_page(args.path)
    except BagError as exc:
        raise UsageError(f"fad-analysis report: {exc}") from None
    Path(args.output).write_text(page, encoding="utf-8")
    doc["page"] = args.output
    return doc, (f"wrote {args.output} ({len(page) / 1e6:.2f} MB; figures: "
                 f"{', '.join(doc['figures']) or 'none'}) for {args.path}: {doc['verdict']}")


def cmd_play(p, args):
    import os

    from fad_analysis.bag.report import BagError
    from fad_analysis.ros.player import play
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")  # as the runner
    remap = {}
    for rule in args.remap:
        source, sep, target = rule.partition(":=")
        if not (sep and source.startswith("/") and target.startswith("/")):
            raise UsageError(f"fad-analysis play: --remap {rule!r}: expected /FROM:=/TO")
        remap[source] = target
    terminal = sys.stderr.isatty() and not args.json
    try:
        doc = play(args.path, args.rate, args.topics, args.wait_for_readers,
                   warn=lambda line: print(line, file=sys.stderr),
                   start_offset=args.start_offset, loop=args.loop, remap=remap,
                   clock_hz=args.clock,
                   progress=(lambda line: print(f"\r{line}", end="", file=sys.stderr))
                   if terminal else None)
    except BagError as exc:
        raise UsageError(f"fad-analysis play: {exc}") from None
    if terminal:
        print(file=sys.stderr)
    played = sum(doc["played"].values())
    late = doc["lateness_us"]
    return doc, (f"played {played} messages on {len(doc['played'])} topics of {args.path}: "
                 f"{doc['log_span_seconds']:g} s of log time in {doc['seconds']:g} s "
                 f"(x{doc['pace'] or 0:g} of the recorded pace, asked x{args.rate:g}); "
                 f"late against the bag's timing: p50 {late['p50']} us, p99 {late['p99']} us")
