"""The calibration certificate: every item a quality department files, as HTML and as a PDF
that renders (pdftoppm) and reads back (pdftotext); ``accelcal certificate`` from the store."""

from __future__ import annotations

import os
import re
import shutil
import subprocess

import pytest

from app.cli.commands import main
from calib_engine.support.errors import EXIT_GATE, EXIT_OK, EXIT_USAGE
from calib_engine.production.certificate import certificate_html, info_from_record, parameter_rows
from tests.export_fixtures import make_calibration
from tests.fakes.hostile_strings import HOSTILE
from tests.store_fixtures import store, store_url  # noqa: F401

VERIFIED = {"passed": True, "units": "g",
            "residuals": [{"pose": k + 1, "residual": 0.0003 * (-1) ** k * (k + 1), "sigma": 0.0008} for k in range(6)]}


def _poppler(tool: str) -> str:
    path = shutil.which(tool)
    if path is None:
        msg = f"{tool} not found: install the Debian package poppler-utils"
        if os.environ.get("CI", "").lower() in ("1", "true", "yes"):
            pytest.fail(msg)
        pytest.skip(msg)
    return path


def _stored(store, verification=None, **cal_kw):
    cal = make_calibration(seed=1, **cal_kw)
    cal.device["serial"] = "SN-00042"
    rec = store.add(cal, station="bench-2", operator="Ada Lovelace")
    return store.attach_verification(rec.id, verification) if verification else rec


def test_the_certificate_names_board_serial_station_operator_date_gravity_model_and_session_hash(store):
    rec = _stored(store)
    page = certificate_html(rec.load(), info_from_record(rec))
    for text in ("board-7", "SN-00042", "bench-2", "Ada Lovelace", "2026-01-05T10:00:00+00:00", "Gravity source",
                 "1 g (output in g)", "symmetric: a = M (raw - b), raw in counts, a in g", "gnls", "ab" * 32,
                 "/data/board-7.csv", f"record {rec.id}"):
        assert text in page, text


def test_every_parameter_has_its_standard_and_expanded_uncertainty_with_k_2(store):
    rec = _stored(store)
    cal = rec.load()
    rows = parameter_rows(cal)
    assert [r[0] for r in rows] == ["sx", "sy", "sz", "sxy", "sxz", "syz", "bx", "by", "bz"]
    page = certificate_html(cal, info_from_record(rec))
    for name, value, u, big_u, unit in rows:
        assert big_u == pytest.approx(2 * u) and u == pytest.approx(cal.sigma()[name])
        assert re.search(rf"<td>{name}</td><td[^>]*>{value:.8g}</td><td[^>]*>{u:.3g}</td><td[^>]*>{big_u:.3g}</td>", page)


def test_m_per_s2_output_states_the_gravity_value_used():
    cal = make_calibration("m/s^2", seed=2)
    cal.gravity = 9.80123
    assert "9.80123 m/s^2" in certificate_html(cal) and "local gravity given" in certificate_html(cal)


def test_gates_and_verification_residuals_are_listed_and_decide_the_verdict(store):
    rec = _stored(store, VERIFIED)
    page = certificate_html(rec.load(), info_from_record(rec))
    assert "rms_residual" in page and "-0.0018" in page and "2.25" in page and ">PASS<" in page
    failed = store.attach_verification(rec.id, {**VERIFIED, "passed": False})
    page = certificate_html(failed.load(), info_from_record(failed))
    assert ">FAIL<" in page and "verification FAILED" in page


def test_the_verification_of_accelcal_verify_is_shown_rest_by_rest_in_mg(store):
    # the shape of calib_engine.verification.Verification.to_dict (plus BoardVerification's keys)
    ver = {"passed": False, "k": 3.0, "rms_mg": 1.2, "max_abs_mg": 2.9, "corrected_on": "board",
           "rests": [{"residual_mg": 0.41, "sigma_mg": 0.5, "limit_mg": 1.5, "passed": True},
                     {"residual_mg": -2.9, "sigma_mg": 0.5, "limit_mg": 1.5, "passed": False}]}
    rec = _stored(store, ver)
    page = certificate_html(rec.load(), info_from_record(rec))
    assert "2 rest(s) of the corrected output, residual |a| - g in mg (limit k = 3 sigma), corrected on the board" in page
    assert re.search(r"<td>2</td><td[^>]*>-2.9</td><td[^>]*>0.5</td><td[^>]*>5.80</td><td[^>]*>1.5</td><td><b>FAIL</b>", page)
    assert ">FAIL<" in page and "verification FAILED" in page


def test_an_unverified_board_says_so_and_a_failed_gate_fails_the_certificate(store):
    rec = _stored(store)
    assert "Not verified" in certificate_html(rec.load(), info_from_record(rec))
    cal = make_calibration(seed=3, created="2026-02-01T10:00:00+00:00")
    cal.quality["pass"] = False
    cal.quality["checks"][0]["pass"] = False
    page = certificate_html(cal)
    assert ">FAIL<" in page and "a quality gate failed" in page and "<b>FAIL</b>" in page


@pytest.mark.parametrize("text", HOSTILE[:12])
def test_text_from_the_calibration_is_escaped(text):
    cal = make_calibration(seed=1, device="<script>x</script>" + text)
    cal.device["serial"] = "</td></tr></table><h1>" + text
    page = certificate_html(cal)
    assert "<script>" not in page and "</td></tr></table><h1>" not in page


def test_certificate_command_writes_html_from_the_store_and_exits_by_the_verdict(store, tmp_path, capsys):
    _stored(store, VERIFIED)
    out = tmp_path / "board-7.html"
    assert main(["certificate", "board-7", "--out", str(out), "--store", store.url]) == EXIT_OK
    assert "SN-00042" in out.read_text() and "PASS" in capsys.readouterr().out
    rec = store.in_force("board-7")
    store.attach_verification(rec.id, {**VERIFIED, "passed": False})
    assert main(["certificate", "board-7", "--out", str(out), "--store", store.url]) == EXIT_GATE


def test_certificate_of_an_unknown_board_or_a_wrong_suffix_is_bad_usage(tmp_path, capsys):
    url = f"sqlite:///{tmp_path}/s.db"
    assert main(["certificate", "nope", "--out", str(tmp_path / "c.pdf"), "--store", url]) == EXIT_USAGE
    assert "no passed calibration of device 'nope'" in capsys.readouterr().err
    assert main(["certificate", "nope", "--out", str(tmp_path / "c.doc"), "--store", url]) == EXIT_USAGE


def test_the_pdf_certificate_renders_to_a_page_image_and_its_text_reads_back(tmp_path, capsys):
    pdftoppm, pdftotext = _poppler("pdftoppm"), _poppler("pdftotext")
    from calib_engine.production.store import open_store

    with open_store(tmp_path / "store") as s:
        _stored(s, VERIFIED)
    pdf = tmp_path / "board-7.pdf"
    assert main(["certificate", "board-7", "--out", str(pdf), "--store", str(tmp_path / "store")]) == EXIT_OK
    assert pdf.read_bytes().startswith(b"%PDF")
    subprocess.run([pdftoppm, "-r", "50", "-png", "-f", "1", "-l", "1", str(pdf), str(tmp_path / "page")], check=True)
    (png,) = tmp_path.glob("page*.png")
    assert png.read_bytes().startswith(b"\x89PNG") and png.stat().st_size > 10_000  # a page with content, not blank
    text = subprocess.run([pdftotext, "-layout", str(pdf), "-"], check=True, capture_output=True, text=True).stdout
    for item in ("calibration certiﬁcate", "board-7", "SN-00042", "bench-2", "Ada Lovelace", "Gravity source",
                 "U (k=2)", "rms_residual", "Passed: 6 rest(s)", "PASS", "ababab"):
        assert item.replace("ﬁ", "fi") in text.replace("ﬁ", "fi"), item
    for name in ("sx", "sy", "sz", "sxy", "sxz", "syz", "bx", "by", "bz"):
        assert re.search(rf"^\s*{name}\s+-?\d", text, re.M), name


def test_batch_writes_a_pdf_and_an_html_certificate_per_calibrated_board(tmp_path, capsys):
    from calib_engine.sessions.writer import write_session
    from calib_engine.sim.simulate import simulate_recording

    rec, _ = simulate_recording(seed=5)
    rec.metadata["device"] = "jig-1"
    write_session(tmp_path / "in" / "jig1.csv", rec)
    (tmp_path / "in" / "bad.csv").write_text("t,ax,ay,az\n0,0,0,1\n")
    main(["batch", str(tmp_path / "in"), "--out", str(tmp_path / "out"), "--quiet", "--station", "line-3",
          "--store", str(tmp_path / "store")])
    folder = tmp_path / "out" / "jig-1"
    assert (folder / "certificate.pdf").read_bytes().startswith(b"%PDF")
    page = (folder / "certificate.html").read_text()
    assert "line-3" in page and "record 1 of the record store" in page
    assert not (tmp_path / "out" / "bad" / "certificate.html").exists()  # no calibration, no certificate
