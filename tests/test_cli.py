"""`fad-analysis` as other tools call it: JSON contracts, plots, and bad input."""

import json
import subprocess
import sys

import pytest

from graph_support import ROOT, assert_error


def cli(*args, check=True):
    result = subprocess.run([sys.executable, "-m", "fad_analysis.cli", *args],
                            capture_output=True, text=True, timeout=300, cwd=ROOT)
    if check:
        assert result.returncode == 0, result.stderr
    return result


def cli_json(*args):
    return json.loads(cli(*args, "--json").stdout)


def test_routh():
    doc = cli_json("routh")
    assert doc["stable"] is True and len(doc["coefficients"]) == 5
    assert len(doc["first_column"]) == 5


def test_critical_delay_contract():
    doc = cli_json("critical-delay")
    assert doc["stable_at_zero_delay"] is True
    assert round(doc["d_c"], 4) == 0.1599 and round(doc["T"], 5) == 0.11131
    assert abs(doc["omega_c"] - 11.1765) < 5e-4
    assert doc["crossing_delays"] == sorted(doc["crossing_delays"])
    assert all(d < 2.0 for d in doc["crossing_delays"]) and len(doc["crossing_delays"]) == 4


def test_critical_delay_degenerate_cases():
    doc = cli_json("critical-delay", "--set", "Gp=0", "--set", "Gv=0")
    assert doc["d_c"] is None and "stable for every" in doc["message"]


def test_roots_and_sampled():
    roots = cli_json("roots", "--d1", "0.6", "--d2", "0.15")
    assert roots["stable"] is False and roots["spectral_abscissa"] > 0
    assert {"re", "im"} <= set(roots["rightmost"][0])
    same_tick = ("--set", "pipeline=0")
    sampled = cli_json("sampled", *same_tick, "--set", "zoh_lead=0", "--rate", "1000",
                       "--d1", "0.04", "--d2", "0.04", "--min-rate")
    assert sampled["stable"] is False and sampled["spectral_radius"] > 1
    assert 1500 < sampled["min_stable_rate_hz"] < 2200
    lead = cli_json("sampled", *same_tick, "--set", "zoh_lead=0.5", "--d1", "0.04",
                    "--d2", "0.04")
    assert lead["stable"] is True and lead["one_tick_late"]["stable"] is False
    pipelined = cli_json("sampled", "--d1", "0.04", "--d2", "0.04")  # the defaults
    assert pipelined["pipeline"] == 1 and pipelined["stable"] is True
    gains = cli_json("sampled", "--d1", "0.01", "--d2", "0.01", "--max-gain")
    assert gains["stable_KA_bands"] and gains["stable_KA_searched"] == [1.0, 1e6]
    assert gains["max_stable_KA"] == gains["stable_KA_bands"][-1][1]
    assert gains["stable_KA_note"].endswith("(searched 1 to 1e+06)")
    # the lowest-rate search (minutes for some operators) runs only when asked
    assert "min_stable_rate_hz" not in pipelined and "min_stable_rate_hz" not in lead
    assert pipelined["growth_rate"] <= lead["growth_rate"]


def test_sweep_and_chart_with_plots(tmp_path):
    sweep = cli_json("sweep", "--param", "KA", "--from", "50", "--to", "200", "--num", "151",
                     "--plot", str(tmp_path / "fig2.png"))
    assert len(sweep["values"]) == 151 and len(sweep["d_c"]) == 151
    assert sweep["d_c"][0] > sweep["d_c"][-1]  # Fig. 2: d_c falls with K_A
    assert (tmp_path / "fig2.png").stat().st_size > 10_000
    chart = cli_json("chart", "--d1-max", "0.8", "--d2-max", "0.45", "--n1", "40", "--n2", "30",
                     "--plot", str(tmp_path / "chart.png"))
    assert len(chart["unstable"]) == 30 and len(chart["unstable"][0]) == 40
    assert chart["points"]["p1"]["unstable_roots"] == 0
    assert (tmp_path / "chart.png").stat().st_size > 10_000


def test_json_output_is_only_json():
    result = cli("sweep", "--num", "5", "--json")
    json.loads(result.stdout)
    assert result.stderr == ""


@pytest.mark.parametrize("args,words", [
    (["routh", "--set", "M=-1"], ["'M'", ">= 0.01"]),
    (["routh", "--set", "nope=1"], ["unknown parameter 'nope'"]),
    (["roots", "--d1", "-0.1"], ["--d1", ">= 0"]),
    (["sweep", "--param", "KA", "--from", "-5"], ["'KA'"]),
    (["chart", "--n1", "0"], ["--n1"]),
    (["frobnicate"], ["invalid choice"]),
    (["routh", "--params", "/nonexistent.yaml"], ["cannot read"]),
])
def test_bad_input_exits_2_with_one_line(args, words):
    assert_error(cli(*args, check=False), words)


def test_malformed_params_file(tmp_path):
    path = tmp_path / "p.yaml"
    path.write_text("KA: [\n")
    assert_error(cli("routh", "--params", str(path), check=False), ["malformed YAML"])
