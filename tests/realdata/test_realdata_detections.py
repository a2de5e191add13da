"""Rest detection on every real recording stays what it was pinned to.

The fixture (tests/fixtures/realdata_detections.json) holds, per real recording (tests/data/realdata, else ../shared/realdata),
the sample ranges of the rests found, the chosen multiplier and the calibration that follows.
It is rewritten only deliberately (``python -m tests.realdata_cases --write``), with a note in the
commit saying what moved and by how much.
"""

import json

import numpy as np
import pytest

from tests.realdata_cases import FIXTURE, cases, run_case

PINNED = json.loads(FIXTURE.read_text())

pytestmark = pytest.mark.realdata


def test_the_fixture_covers_every_case():
    assert sorted(PINNED) == sorted(cases())


@pytest.mark.parametrize("name", sorted(cases()))
def test_detection_is_the_pinned_one(name, realdata):
    got = run_case(realdata, name)
    want = PINNED[name]
    assert got.get("unreadable") == want.get("unreadable")
    assert got.get("rests") == want.get("rests")
    assert got.get("multiplier") == want.get("multiplier")


@pytest.mark.parametrize("name", sorted(n for n in cases() if "params" in PINNED[n]))
def test_calibration_stays_within_its_sigma_of_the_pinned_one(name, realdata):
    got = run_case(realdata, name)
    want = PINNED[name]
    assert "params" in got, got.get("refused")
    moved = {k: abs(got["params"][k] - v) / want["sigma"][k] for k, v in want["params"].items()}
    assert max(moved.values()) < 1.0, moved
    assert got["passed"] == want["passed"]
