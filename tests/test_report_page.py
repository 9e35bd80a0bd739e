"""`fad-analysis report BAG`: one self-contained HTML page of a recorded run."""

import base64
import json
import os
import shutil
import struct
import subprocess
import sys
from html.parser import HTMLParser

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticStatus, KeyValue

from bag_support import TICK_TOPICS, write_bag
from fad_analysis.run_page import scenario_of
from fad_analysis.theory.scheme import run_scheme
from fad_core.tick import period_ns
from fad_core.trajectory import input_quiet_from, input_quiet_over
from fad_msgs_py.names import HEALTH_SUFFIX, MARGINS_STATUS
from fad_msgs_py.params import defaults
from fad_msgs_py.scenarios import load_scenario
from fad_msgs_py.topics import FORCE_SENSOR, HUMAN_STATE, MOTOR_FORCE, PLANT_STATE
from graph_support import ROOT, assert_error

TRIP_S = 3.0


def cli(*args):
    return subprocess.run([sys.executable, "-m", "fad_analysis.cli", *args],
                          capture_output=True, text=True, timeout=300, cwd=ROOT)


def status(name, level, message, **values):
    return DiagnosticStatus(name=name, level=level, message=message,
                            values=[KeyValue(key=k, value=str(v)) for k, v in values.items()])


@pytest.fixture(scope="module")
def tripped_bag(tmp_path_factory):
    """The paper's lift from the scheme, 4 s, with live margins each second and the
    controller's health going to a safe state at TRIP_S."""
    p = {**defaults(), **load_scenario("paper"), "duration": 4.0}
    run = run_scheme(p)
    stamps = np.arange(run.t.size, dtype=np.int64) * period_ns(p["rate"])
    controller = "fad_controller" + HEALTH_SUFFIX
    statuses = [(int(s * 1e9), status(MARGINS_STATUS, DiagnosticStatus.OK, "stable",
                                      sampled_growth_rate=-1.1523, KA=125.0))
                for s in (1.0, 2.0, 3.0)]
    statuses += [(int(0.5e9), status(controller, DiagnosticStatus.OK, "running",
                                     safe_state="false")),
                 (int(TRIP_S * 1e9), status(controller, DiagnosticStatus.ERROR,
                                            "SAFE STATE: a test's trip", safe_state="true",
                                            tripped_at=TRIP_S))]
    bag = tmp_path_factory.mktemp("page") / "lift"
    write_bag(bag, {t: stamps for t in TICK_TOPICS}, p,
              {PLANT_STATE: run.y_e, FORCE_SENSOR: run.force_sensor,
               MOTOR_FORCE: run.motor_force, HUMAN_STATE: run.y_e}, statuses=statuses)
    return bag


@pytest.fixture(scope="module")
def page(tripped_bag, tmp_path_factory):
    out = tmp_path_factory.mktemp("out") / "run.html"
    result = cli("report", str(tripped_bag), "--output", str(out), "--json")
    assert result.returncode == 0, result.stderr
    return out, json.loads(result.stdout)


class Page(HTMLParser):
    """What a browser would fetch and run: every image source, link and script."""

    def __init__(self):
        super().__init__()
        self.images, self.links, self.scripts, self.text = [], [], 0, []

    def handle_starttag(self, tag, attrs):
        attrs = dict(attrs)
        if tag == "img":
            self.images.append(attrs.get("src", ""))
        if tag == "script":
            self.scripts += 1
        for key in ("href", "src"):
            if key in attrs and tag != "img":
                self.links.append(attrs[key])

    def handle_data(self, data):
        self.text.append(data)


def png_size(data: bytes) -> tuple[int, int]:
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and data[12:16] == b"IHDR"
    return struct.unpack(">II", data[16:24])


def test_the_page_is_self_contained_and_its_figures_are_pngs(page):
    out, doc = page
    parsed = Page()
    parsed.feed(out.read_text(encoding="utf-8"))
    assert parsed.scripts == 0 and parsed.links == []  # nothing fetched, nothing run
    assert len(parsed.images) == len(doc["figures"]) == 2, doc["figures"]
    sizes = []
    for src in parsed.images:
        prefix = "data:image/png;base64,"
        assert src.startswith(prefix), src[:40]
        sizes.append(png_size(base64.b64decode(src[len(prefix):], validate=True)))
    # the run figure: three rows of 9 x 2.3 in at 100 dpi; the margins: 9 x 3 in
    assert sorted(sizes) == [(900, 300), (900, 690)], sizes


def test_the_page_says_what_the_bag_report_says_and_when_the_trip_came(page, tripped_bag):
    out, doc = page
    bag = cli("bag", str(tripped_bag), "--json")
    assert bag.returncode == 0, bag.stderr
    report = json.loads(bag.stdout)
    assert doc["verdict"] == report["verdict"]["summary"]
    assert doc["safe_state"] == report["safe_state"]
    assert report["safe_state"]["at_s"] == pytest.approx(TRIP_S)
    assert doc["scenario"] == "paper" and doc["identified"] is False
    parsed = Page()
    parsed.feed(out.read_text(encoding="utf-8"))
    text = " ".join(parsed.text)
    assert report["verdict"]["summary"] in text
    assert f"{TRIP_S:.3f}" in text and "SAFE STATE (fad_controller)" in text
    assert "fad_controller: ERROR SAFE STATE: a test's trip" in text  # the health change
    for section in ("What ran", "Prediction and observation", "Over time", "Live margins",
                    "Faults, safe states and changes", "Messages", "Node health"):
        assert section in text, section


def test_a_page_and_a_bag_report_refuse_what_does_not_apply_in_one_line(tripped_bag, tmp_path):
    assert_error(cli("report", str(tmp_path / "none")), ["no bag at"])
    assert_error(cli("report", str(tripped_bag), "--output", str(tmp_path / "x.png")),
                 ["--output", ".html"])
    assert_error(cli("report", str(tripped_bag), "--output", str(tmp_path / "no" / "x.html")),
                 ["--output"])
    for command in ("bag", "report", "play"):  # the recorded parameters are the bag's
        assert_error(cli(command, str(tripped_bag), "--set", "KA=3000"),
                     [command, "--set", "recorded"])
    assert not list(tmp_path.iterdir())


def test_the_scenario_is_named_from_the_recorded_parameters():
    for name in ("paper", "identify", "fig4_p3"):
        assert scenario_of({**defaults(), **load_scenario(name), "duration": 1.0}) == name
    assert scenario_of({**defaults(), **load_scenario("paper"), "KA": 130.0}) is None


def test_a_perturbed_run_is_never_quiet_once_its_multisine_runs():
    """The live margins identify free motion only: in the `identify` scenario the input
    is quiet between the lift and the multisine, never after it starts (the old rule,
    after the lift alone, took the forced response for growth)."""
    p = {**defaults(), **load_scenario("identify")}
    quiet_from, driven_from = input_quiet_from(p), p["perturb_start"]
    assert quiet_from < driven_from
    assert input_quiet_over(p, quiet_from, driven_from - 0.1)
    assert not input_quiet_over(p, driven_from + 10.0, driven_from + 13.0)
    assert not input_quiet_over(p, quiet_from - 0.1, driven_from - 0.1)  # the lift's end
    paper = {**defaults(), **load_scenario("paper")}
    assert input_quiet_over(paper, input_quiet_from(paper), 1e6)


@pytest.mark.slow
def test_the_page_renders_in_a_headless_chromium(page, tmp_path):
    """In a real browser (Debian's chromium, which `make test-all` installs): every
    image decoded, no console error, a screenshot of the window's size."""
    browser = shutil.which("chromium")
    assert browser, "chromium is not installed (make test-all installs it)"
    out, doc = page
    checked = tmp_path / "checked.html"
    probe = ("<script>window.onerror = e => document.title = 'ERROR ' + e;"
             "window.onload = () => { const bad = [...document.images].filter("
             "i => !i.complete || i.naturalWidth === 0).length;"
             "document.body.setAttribute('data-images', document.images.length + '/' + bad);"
             "};</script>")
    checked.write_text(out.read_text(encoding="utf-8").replace("</head>", probe + "</head>"))
    flags = [browser, "--headless", "--no-sandbox", "--disable-gpu", "--hide-scrollbars",
             "--window-size=1000,1400", "--enable-logging=stderr", "--v=0"]
    env = {**os.environ, "HOME": str(tmp_path)}  # chromium's profile, not the user's
    dom = subprocess.run([*flags, "--dump-dom", f"file://{checked}"], capture_output=True,
                         text=True, timeout=120, env=env)
    assert dom.returncode == 0, dom.stderr[-2000:]
    assert f'data-images="{len(doc["figures"])}/0"' in dom.stdout, dom.stdout[:500]
    assert "<title>ERROR" not in dom.stdout
    console = [line for line in dom.stderr.splitlines() if "CONSOLE" in line]
    assert not console, console
    shot = tmp_path / "shot.png"
    taken = subprocess.run([*flags, f"--screenshot={shot}", f"file://{out}"],
                           capture_output=True, text=True, timeout=120, env=env)
    assert taken.returncode == 0 and shot.is_file(), taken.stderr[-2000:]
    assert png_size(shot.read_bytes()) == (1000, 1400)


def test_a_long_signal_is_drawn_as_its_envelope_with_every_extreme():
    """An hour at 1 kHz is not 3.6 million points on a 900-pixel plot: the page draws the
    least and largest of each run of samples, so no oscillation's extent is lost."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from fad_analysis.run_page_plots import POINTS_DRAWN, _draw
    t = np.arange(5 * POINTS_DRAWN + 3) * 1e-3  # a last, partial run of samples
    y = np.sin(2 * np.pi * 12.4 * t) * np.exp(-0.01 * t)
    y[77_777], y[-1] = 3.0, -2.0  # a spike, and the last sample
    fig, ax = plt.subplots()
    _draw(ax, t, y, "tab:red")
    (band,) = ax.collections
    vertices = np.concatenate([path.vertices for path in band.get_paths()])
    plt.close(fig)
    assert vertices[:, 1].max() == 3.0 and vertices[:, 1].min() == -2.0
    assert len(vertices) <= 2 * POINTS_DRAWN + 10
