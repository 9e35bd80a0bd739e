"""`fad-analysis identify`: the operator at the handles from a bag, or `--design`: what a
planned experiment can tell (fad_analysis.operator)."""

from __future__ import annotations

import argparse

from fad_analysis.cli_arguments import UsageError, ruled
from fad_analysis.operator.text import identification_text, number, span
from fad_msgs_py.params import resolve

__all__ = ["cmd_identify"]


def cmd_identify(p, args):
    from fad_analysis.bag.report import BagError
    from fad_analysis.operator.arm_impedance import NAMES
    from fad_analysis.operator.report import identification_of_bag
    if args.design:
        return _identify_design(args)
    if args.path is None:
        raise UsageError("fad-analysis identify: give a BAG, or --design (with --set/--params "
                          "for the prior operator and the experiment)")
    if args.set or args.params:
        raise UsageError("fad-analysis identify: --set and --params are for --design; a "
                          "bag's parameters are the ones it was recorded with")
    fixed = {}
    for rule in args.fix:
        name, sep, value = rule.partition("=")
        if not sep or name not in NAMES:
            raise UsageError(f"fad-analysis identify: --fix {rule!r}: expected NAME=VALUE "
                              f"with NAME one of {', '.join(NAMES)}")
        try:  # the parameter table's rule, as for --d1 and --rate
            fixed[name] = ruled(name)(value)
        except argparse.ArgumentTypeError as exc:
            raise UsageError(f"fad-analysis identify: --fix {name}: {exc}") from None
    try:
        found = identification_of_bag(args.path, fixed, args.KA)
    except BagError as exc:
        raise UsageError(f"fad-analysis identify: {exc}") from None
    doc = found.doc
    if args.plot and doc.get("identifiable"):
        from fad_analysis.operator.plot import plot_identification
        doc["plot"] = str(plot_identification(found, args.plot))
    return doc, identification_text(doc)


def _identify_design(args):
    from fad_analysis.operator.design import design
    from fad_msgs_py.scenarios import load_scenario
    if args.path is not None or args.fix or args.plot:
        raise UsageError("fad-analysis identify --design: takes no BAG, --fix or --plot; "
                          "the experiment and the prior operator come from --set/--params")
    params = resolve(args.params, args.set, load_scenario("identify"))
    try:
        doc = design(params, args.KA)
    except ValueError as exc:
        raise UsageError(f"fad-analysis identify --design: {exc}") from None
    except ArithmeticError as exc:  # the plant's divergence guard: the loop grows
        raise UsageError(f"fad-analysis identify --design: the experiment's loop is unstable "
                          f"for this operator at K_A = {params['KA']:g} ({exc}); plan it at a "
                          "K_A where it is stable") from None
    lines = [f"predicted 1 sigma for this operator with this experiment "
             f"({doc['lines']} lines, window {doc['window_s'][0]:g}-{doc['window_s'][1]:g} s):"]
    for name, sigma in doc["sigma"].items():
        relative = doc["relative_sigma"][name]
        lines.append(f"  {name:3s} {doc['operator'][name]:<8.4g} +- {sigma:.3g}"
                     + (f" ({100 * relative:.3g} %)" if relative is not None else ""))
    lines.append(f"ray margin {number(doc['margins']['ray_margin'])}, predicted 95 % "
                 f"{span(doc['margins']['ci95']['ray_margin'])}")
    return doc, "\n".join(lines)
