"""The simulated board's time compression (``speed``) and rest length (``rest``): the board's
clock runs faster than the wall clock, its timestamps keep the nominal spacing, and the whole
transport -> parser -> SampleStream path is the one a real board takes."""

from __future__ import annotations

import math
import time

import numpy as np
import pytest

from devices.errors import DeviceURLError
from devices.stream import SampleStream
from devices.transports.simulated import SimulatedBoard
from devices.urls import parse_url


def _stream_for(url: str, wall_s: float):
    """Everything the stream delivered in about ``wall_s`` s of wall time, and that time."""
    with SampleStream(url) as stream:
        sub = stream.subscribe("test")
        t0 = time.monotonic()
        ts = []
        while time.monotonic() - t0 < wall_s:
            ts.append(sub.pull(timeout=0.05).t)
        wall = time.monotonic() - t0
    return np.concatenate(ts), wall


def test_speed_10_delivers_ten_times_the_rate_per_wall_second_at_the_nominal_spacing():
    t, wall = _stream_for("sim://?seed=1&rate=200&speed=10", 1.0)
    per_wall_s = len(t) / wall
    assert 0.8 * 2000 < per_wall_s < 1.1 * 2000, per_wall_s
    dt = np.diff(t)
    np.testing.assert_allclose(dt, 1 / 200, atol=2e-6)  # board time: 6-decimal text timestamps
    assert t[-1] - t[0] == pytest.approx((len(t) - 1) / 200, rel=1e-6)


def test_without_speed_the_board_runs_in_real_time():
    t, wall = _stream_for("sim://?seed=1&rate=200", 0.6)
    assert 0.7 * 200 < len(t) / wall < 1.1 * 200


def test_speed_max_delivers_as_fast_as_the_reader_takes_them():
    t, wall = _stream_for("sim://?seed=1&rate=200&speed=max&count=20000", 0.5)
    assert len(t) == 20000  # 100 s of board time in under half a second
    np.testing.assert_allclose(np.diff(t), 1 / 200, atol=2e-6)


def test_speed_and_rest_are_typed_options_of_a_sim_url():
    o = parse_url("sim://?speed=3&rest=2.5").options
    assert o == {"speed": 3.0, "rest": 2.5}
    assert math.isinf(parse_url("sim://?speed=max").options["speed"])


@pytest.mark.parametrize("url, words", [
    ("sim://?speed=-2", "speed='-2' must be positive"),
    ("sim://?rest=0", "rest='0' must be a positive number of seconds"),
    ("sim://?rest=long", "rest='long' is not a number"),
])
def test_bad_speed_or_rest_values_are_named(url, words):
    with pytest.raises(DeviceURLError, match=words):
        parse_url(url)


def _true_runs(board: SimulatedBoard, n: int) -> tuple[list[float], list[float]]:
    """Lengths (s) of the complete true rests and moves in the board's next ``n`` samples."""
    flags = []
    for _ in range(n):
        board.produce(1)
        flags.append(board.sim.at_rest)
    f = np.array(flags)
    runs = np.split(f, np.flatnonzero(np.diff(f.astype(int))) + 1)[1:-1]  # drop the partial ends
    rests = [len(r) / board.rate for r in runs if r[0]]
    moves = [len(r) / board.rate for r in runs if not r[0]]
    return rests, moves


def test_rest_sets_the_tours_rest_length_and_short_rests_get_short_moves():
    rests, moves = _true_runs(SimulatedBoard(rate=100, seed=2, rest=1.2), 3000)
    assert len(rests) >= 8
    assert all(1.2 - 0.02 <= r <= 1.3 * 1.2 + 0.02 for r in rests), rests
    assert all(0.6 - 0.02 <= m <= 1.0 + 0.02 for m in moves), moves


def test_long_rests_keep_moves_of_one_to_two_seconds():
    rests, moves = _true_runs(SimulatedBoard(rate=100, seed=2, rest=3.0), 3000)
    assert rests and all(3.0 - 0.02 <= r <= 3.9 + 0.02 for r in rests), rests
    assert all(1.0 - 0.02 <= m <= 2.0 + 0.02 for m in moves), moves


def test_a_sped_up_board_can_still_be_turned_from_outside():
    with SampleStream("sim://?seed=1&rate=200&speed=20") as stream:
        sub = stream.subscribe("test")
        stream.transport.set_direction([0.0, 1.0, 0.0])
        time.sleep(0.4)  # 8 s of board time: the move is over and the board rests there
        sub.pull()
        time.sleep(0.1)
        acc = sub.pull(timeout=0.1).acc
    mean = acc.mean(axis=0)
    assert mean[1] > 0.9 and abs(mean[0]) < 0.1 and abs(mean[2]) < 0.1, mean


def test_accelcal_sim_takes_speed_and_rest(capsys):
    from app.cli import main

    assert main(["sim", "--speed", "50", "--rest", "1", "--rate", "100", "--count", "20"]) == 0
    rows = [line for line in capsys.readouterr().out.splitlines() if line and line[0].isdigit()]
    assert len(rows) == 20 and rows[-1].startswith("0.19")
