"""HTML reports: self-contained, and showing coverage, residuals, parameters +- sigma and gates."""

from __future__ import annotations

import re

from calib_engine.production.report import SummaryRow, device_report, failure_report, pose_residuals, summary_page
from tests.export_fixtures import make_calibration


def _no_external_assets(html: str) -> bool:
    no_ns = html.replace('xmlns="http://www.w3.org/2000/svg"', "")
    return not re.search(r"(src|href)\s*=\s*[\"']?(https?:|//)|<script|<link|@import|url\(", no_ns, re.I)


def test_device_report_is_self_contained():
    assert _no_external_assets(device_report(make_calibration()))


def test_coverage_map_has_one_dot_per_enabled_pose():
    cal = make_calibration()
    cal.poses[3].enabled = False
    cover = device_report(cal).split("Coverage of orientations")[1].split("Residual per pose")[0]
    assert cover.count("<circle") == len(cal.poses) - 1


def test_residual_plot_has_a_bar_and_a_sigma_whisker_per_pose():
    cal = make_calibration()
    plot = device_report(cal).split('aria-label="residual per pose"')[1].split("</svg>")[0]
    assert plot.count("<rect") == len(cal.poses)
    assert plot.count('stroke="#b3261e"') == len(cal.poses)


def test_pose_residuals_are_the_calibrated_norm_minus_gravity():
    cal = make_calibration()
    r, sig = pose_residuals(cal)
    assert abs(r).max() < 1e-3 and (sig > 0).all() and len(r) == len(cal.poses)


def test_parameters_are_shown_with_sigma_in_both_gauges():
    cal = make_calibration()
    html = device_report(cal)
    for name in ("sx", "syz", "bz", "kx", "txy", "tyz"):
        assert f"<td>{name}</td>" in html
    assert f"{cal.sigma('symmetric')['bx']:.3g}" in html
    assert f"{cal.sigma('upper-triangular')['txy']:.3g}" in html


def test_a_failed_gate_shows_its_value_limit_reason_and_advice():
    cal = make_calibration()
    cal.quality["pass"] = False
    cal.quality["checks"].append({"name": "sigma_bias", "value": 0.004, "limit": 0.002, "pass": False,
                                  "reason": "sigma of bz is 4 mg", "advice": "add rests with z pointing up and down"})
    html = device_report(cal)
    assert "QUALITY GATE FAILED" in html and "sigma of bz is 4 mg" in html
    assert "What to do: add rests with z pointing up and down" in html and ">FAIL<" in html


def test_failure_report_says_why_and_what_to_do_and_escapes_text():
    html = failure_report("<board>", "x.csv", "only 5 poses", "turn the board to 9 more orientations", {"poses": 5})
    assert "COULD NOT CALIBRATE" in html and "&lt;board&gt;" in html and "<board>" not in html
    assert "turn the board to 9 more orientations" in html and _no_external_assets(html)


def test_summary_page_counts_outcomes_and_links_each_device_report():
    rows = [SummaryRow("a.csv", "a", "passed", folder="a", poses=20, rms_residual=1e-4, units="g"),
            SummaryRow("b.csv", "b", "gate_failed", failed_gates="rms_residual", reason="RMS 3 mg", folder="b"),
            SummaryRow("c.csv", "c", "failed", reason="line 7: not a number", folder="c")]
    html = summary_page(rows)
    assert "3 recordings: 1 passed, 1 failed a quality gate, 1 could not be calibrated" in html
    assert all(f'href="{x}/report.html"' in html for x in "abc") and "line 7: not a number" in html
    assert _no_external_assets(html)
