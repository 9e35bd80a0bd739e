"""`fad-analysis report BAG`: a recorded run on one self-contained HTML page.

No server, no network, no script: the figures are PNG inside the page (data: URIs) and
the style is inline, so that the page can be mailed, archived or opened anywhere. What it
says is `fad-analysis bag`'s report (and, for a perturbed run, `identify`'s), laid out
with the run's signals, live margins and events on one time axis.
"""

from __future__ import annotations

import base64
import datetime
import html
import io
from pathlib import Path
from typing import Any

from fad_analysis.run_page_plots import governor_figure, margins_figure, run_figure
from fad_analysis.bag.report import BagData, analyse, read_bag
from fad_msgs_py.names import HUMAN_STATE, PLANT_STATE
from fad_msgs_py.params import SCHEMA, ParamError, defaults

__all__ = ["run_page", "scenario_of"]

#: Keys a scenario does not fix: the runner's (who reads, where the bag goes) and how
#: long or in which mode it was asked to run.
NOT_THE_SCENARIOS = ("observers", "recorders", "bag_path", "duration", "mode")
#: Shown whatever their value: the loop of the paper.
ALWAYS_SHOWN = ("KA", "Kd", "Kp", "d1", "d2", "J", "B", "K", "Gp", "Gv", "rate", "pipeline",
                "zoh_lead")

STYLE = """
body { font-family: sans-serif; max-width: 960px; margin: 1em auto; color: #222; }
h1 { font-size: 1.5em; } h2 { font-size: 1.2em; border-bottom: 1px solid #ccc; }
table { border-collapse: collapse; margin: 0.5em 0; font-size: 0.9em; }
td, th { border: 1px solid #ccc; padding: 2px 6px; text-align: left; vertical-align: top; }
.verdict { padding: 0.5em; background: #eef5ee; border-left: 4px solid #393; }
.alarm { background: #fbeeee; border-left-color: #c33; }
.changed { font-weight: bold; }
img { max-width: 100%; }
pre { background: #f6f6f6; padding: 0.5em; font-size: 0.85em; overflow-x: auto; }
"""


def scenario_of(params: dict[str, Any]) -> str | None:
    """The shipped scenario the recorded parameters are (every value it sets equal; the
    most specific one if several are), or None."""
    from fad_msgs_py.scenarios import load_scenario, scenario_names
    best: tuple[str, int] | None = None
    for name in scenario_names():
        try:
            given = load_scenario(name)
        except ParamError:
            continue
        if all(params.get(k) == v for k, v in given.items() if k not in NOT_THE_SCENARIOS):
            if best is None or len(given) > best[1]:
                best = (name, len(given))
    return best[0] if best else None


def run_page(path: str | Path) -> tuple[str, dict[str, Any]]:
    """The page of the bag at `path`, and what it holds as a JSON-ready dictionary."""
    data = read_bag(path)
    report = analyse(path, data)
    plant = data.stamps.get(PLANT_STATE, ())
    origin = int(min(plant)) if len(plant) else 0
    events = [((stamp - origin) * 1e-9, what) for stamp, what in sorted(data.events)]
    figures = {"run": run_figure(data, report, origin, events),
               "margins": margins_figure(data, report, origin, events),
               # the truth only for a simulated operator: the bag holds the human's states
               "governor": governor_figure(data, report, origin,
                                           data.counts.get(HUMAN_STATE, 0) > 0)}
    identification = _identification(path, data)
    if identification:
        figures["operator"] = identification["figure"]
    scenario = scenario_of(data.params)
    sections = [_verdict(report), _what_ran(data, scenario),
                _prediction(report), _over_time(figures, events),
                _events(report, events), _operator(identification),
                _messages(report), _health(report), _problems(report)]
    title = f"fad run: {Path(path).name}"
    page = ("<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">"
            f"<title>{_e(title)}</title><style>{STYLE}</style></head><body>"
            f"<h1>{_e(title)}</h1><p>{_e(str(path))}; page written by fad-analysis report "
            f"on {datetime.date.today().isoformat()}.</p>"
            + "".join(s for s in sections if s) + "</body></html>\n")
    doc = {"bag": str(path), "scenario": scenario,
           "figures": sorted(name for name, png in figures.items() if png),
           "verdict": report["verdict"]["summary"],
           "safe_state": report.get("safe_state"), "events": len(events),
           "identified": bool(identification and identification["doc"].get("identifiable")),
           "problems": report["problems"]}
    return page, doc


def _e(text: Any) -> str:
    return html.escape(str(text))


def _img(png: bytes | None, alt: str) -> str:
    if not png:
        return ""
    return (f'<p><img alt="{_e(alt)}" src="data:image/png;base64,'
            f'{base64.b64encode(png).decode()}"></p>')


def _table(header: list[str], rows: list[list[Any]]) -> str:
    head = "".join(f"<th>{_e(h)}</th>" for h in header)
    body = "".join("<tr>" + "".join(f"<td>{_e(c)}</td>" for c in row) + "</tr>" for row in rows)
    return f"<table><tr>{head}</tr>{body}</table>"


def _verdict(report: dict[str, Any]) -> str:
    verdict = report["verdict"]
    alarming = report.get("safe_state") or "unstable" in (
        verdict.get("observed"), verdict.get("predicted_sampled"))
    return (f"<h2>Verdict</h2><p class=\"verdict{' alarm' if alarming else ''}\">"
            f"{_e(verdict['summary'])}</p>")


def _what_ran(data: BagData, scenario: str | None) -> str:
    p, base = data.params, defaults()
    if scenario:
        from fad_msgs_py.scenarios import load_scenario
        base = {**base, **load_scenario(scenario)}
    ran = (f"{p['mode']} at {p['rate']:g} Hz, {p['duration']:g} s asked, "
           f"{len(data.stamps.get(PLANT_STATE, []))} carriage states recorded; parameters "
           + (f"of the scenario <b>{_e(scenario)}</b>" if scenario else
              "of no shipped scenario (the paper's defaults below for comparison)"))
    shown = [name for name in SCHEMA if name in ALWAYS_SHOWN
             or (name not in NOT_THE_SCENARIOS and p.get(name) != base.get(name))]
    changed = ' class="changed"'
    rows = "".join(
        f"<tr{changed if p.get(n) != base.get(n) else ''}><td>{_e(n)}</td>"
        f"<td>{_e(p.get(n))}</td><td>{_e(base.get(n))}</td><td>{_e(SCHEMA[n].unit)}</td>"
        f"<td>{_e(SCHEMA[n].description)}</td></tr>" for n in shown)
    against = "the scenario's" if scenario else "the paper's"
    return (f"<h2>What ran</h2><p>{ran}.</p><table><tr><th>parameter</th><th>recorded</th>"
            f"<th>{against}</th><th>unit</th><th>meaning</th></tr>{rows}</table>"
            "<p>Bold: differs from " + against + " value (set for this run, or changed "
            "while it ran: see the events).</p>")


def _number(x: Any, digits: int = 4, sign: str = "") -> str:
    """`sign` "+": a growth rate, whose sign is its meaning."""
    return "-" if x is None else f"{x:{sign}.{digits}f}" if isinstance(x, float) else str(x)


def _prediction(report: dict[str, Any]) -> str:
    pred, ident = report["predicted"], report["identified"]
    sampled, continuous = pred["sampled"], pred["continuous"]
    rows = [[f"predicted, the loop sampled at {sampled['rate']:g} Hz",
             _number(sampled["growth_rate"], sign="+"), _number(sampled["frequency_hz"], 3),
             "stable" if sampled["stable"] else "unstable"],
            ["predicted, continuous (the paper's loop)",
             _number(continuous["growth_rate"], sign="+"),
             _number(continuous["frequency_hz"], 3),
             "stable" if continuous["stable"] else "unstable"],
            ["identified from the recorded force", _number(ident.get("growth_rate"), sign="+"),
             _number(ident.get("frequency_hz"), 3),
             ident.get("note") or report["verdict"].get("observed") or "-"]]
    out = "<h2>Prediction and observation</h2>" + _table(
        ["", "growth rate (1/s)", "frequency (Hz)", "verdict"], rows)
    if report.get("effort"):
        e, lift = report["effort"], report["lift"]
        out += _table(["", "value"], [
            ["human force over the last second (N)", f"{e['human_force_N']:.4f}"],
            ["expected, (W + K_p y_e) / K_A (N)", f"{e['expected_N']:.4f}"],
            ["share of the load's weight", f"{100 * e['fraction_of_weight']:.2f} %"],
            ["final y_e (m), target", f"{lift['final_y_e']:.4f}, {lift['target']:g}"],
            ["rise (10-90 %), settling (2 %) (s)",
             f"{_number(lift['rise_time_s'], 3)}, {_number(lift['settling_time_s'], 3)}"]])
    return out


def _over_time(figures: dict[str, bytes | None], events: list) -> str:
    marks = ("Red dashed: the safe state. Grey dotted: the first events of the table "
             "below." if events else "Red dashed: the safe state, if one came.")
    out = ("<h2>Over time</h2><p>Seconds from the carriage's first recorded state, on the "
           f"run's own clock. {marks}</p>" + _img(figures["run"], "human force, carriage "
                                                   "position and motor force against time"))
    if not figures["run"]:
        out += "<p>The bag holds no force, carriage or motor samples.</p>"
    out += "<h2>Live margins</h2>"
    if figures["margins"]:
        out += ("<p>As the analysis node published them while the run went on: the sampled "
                "loop's predicted growth rate at the parameters then in force (coloured by "
                "the level it gave) and, where it had a quiet window, the growth rate it "
                "identified from the data.</p>" + _img(figures["margins"], "live margins"))
    else:
        out += "<p>None in the bag (recorded without the analysis node's margins).</p>"
    if figures.get("governor"):
        out += ("<h2>K_A governor</h2><p>Each decision from the moment it takes effect: the "
                "gain it set (the controller slews to it), the estimate's 95 % interval of "
                "the growth there and, for a simulated operator, the true growth at the "
                "gain then in force.</p>" + _img(figures["governor"], "the K_A governor"))
    return out


def _events(report: dict[str, Any], events: list[tuple[float, str]]) -> str:
    rows = [[f"{at:.3f}", what] for at, what in events]
    trip = report.get("safe_state")
    if trip:
        rows.append([f"{trip['at_s']:.3f}", f"SAFE STATE ({trip['node']}): {trip['reason']}"])
        rows.sort(key=lambda row: float(row[0]))
    if not rows:
        return "<h2>Faults, safe states and changes</h2><p>None.</p>"
    return "<h2>Faults, safe states and changes</h2>" + _table(["t (s)", "what"], rows)


def _identification(path, data: BagData) -> dict[str, Any] | None:
    """`identify` of a perturbed run, with its figure; None for a run without the
    multisine (nothing to identify from)."""
    if not data.params.get("perturb_rms"):
        return None
    from fad_analysis.operator.plot import plot_identification
    from fad_analysis.operator.report import identification_of_bag
    found = identification_of_bag(path)
    out: dict[str, Any] = {"doc": found.doc, "figure": None}
    if found.doc.get("identifiable"):
        png = io.BytesIO()
        plot_identification(found, png)
        out["figure"] = png.getvalue()
    return out


def _operator(identification: dict[str, Any] | None) -> str:
    if identification is None:
        return ""
    from fad_analysis.operator.text import identification_text
    return ("<h2>The operator (fad-analysis identify)</h2>"
            + _img(identification["figure"], "operator")
            + f"<pre>{_e(identification_text(identification['doc']))}</pre>")


def _messages(report: dict[str, Any]) -> str:
    rows = []
    for topic, count in report["topics"].items():
        gap = report["gaps"].get(topic, {})
        rows.append([topic, report["types"].get(topic, ""), count, gap.get("gaps", ""),
                     gap.get("missing_ticks", gap.get("late_ticks", ""))])
    return "<h2>Messages</h2>" + _table(
        ["topic", "type", "messages", "gaps", "missing (lockstep) or late (realtime) ticks"],
        rows)


def _health(report: dict[str, Any]) -> str:
    if not report["health"]:
        return ""
    rows = [[node, h["worst"], h["first_error"] or "", h.get("last", "")]
            for node, h in sorted(report["health"].items())]
    return "<h2>Node health</h2>" + _table(["node", "worst", "first error", "last report"],
                                            rows)


def _problems(report: dict[str, Any]) -> str:
    if not report["problems"]:
        return "<h2>Problems of the recording</h2><p>None found.</p>"
    return ("<h2>Problems of the recording</h2><ul>"
            + "".join(f"<li>{_e(p)}</li>" for p in report["problems"]) + "</ul>")
