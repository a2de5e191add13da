"""A recording kept on disk (calib_engine.sessions.spill) reads back the very values the in-memory
reader holds: every slice, the times it computes, its median step, and a whole file read into it."""

import warnings

import numpy as np
import pytest

from calib_engine.sessions.reader import read_session, read_session_streamed
from calib_engine.support.errors import InputError
from calib_engine.sessions.spill import Spill, SpilledArray, StreamedRecording, row_times, streamed_median_step
from calib_engine.sessions.writer import write_session
from calib_engine.sim.render import Environment
from calib_engine.sim.simulate import simulate_recording


@pytest.fixture
def spill(tmp_path):
    with Spill(tmp_path) as s:
        yield s


def spilled(values: np.ndarray, spill: Spill) -> SpilledArray:
    w = spill.writer(1 if values.ndim == 1 else values.shape[1])
    for i in range(0, len(values), 333):  # written in pieces, as the reader writes its chunks
        w.add(values[i : i + 333])
    out = w.done()
    return out[:, 0] if values.ndim == 1 else out


def test_every_slice_of_a_spilled_array_is_that_slice_of_the_array(spill, rng):
    x = rng.normal(size=(5000, 3))
    arr = spilled(x, spill)
    assert len(arr) == 5000 and arr.shape == (5000, 3)
    for key in (slice(0, 5000), slice(17, 4000), slice(4990, 6000), slice(10, 10), slice(None, None, 7),
                slice(3, None, 100), slice(-50, None)):
        assert np.array_equal(arr[key], x[key]), key
    assert np.array_equal(arr[1234], x[1234]) and np.array_equal(arr[-1], x[-1])
    assert np.array_equal(arr[:, 1][100:200], x[100:200, 1])
    assert np.array_equal(np.asarray(arr), x)


def test_times_scaled_or_counted_from_rows_are_the_values_the_reader_computes(spill, rng):
    raw = np.cumsum(rng.uniform(0.9, 1.1, 3000))  # a clock in ms
    t = spilled(raw, spill)
    t *= 0.001
    expect = raw.copy()
    expect *= 0.001
    assert np.array_equal(np.asarray(t), expect)
    counted = np.arange(3000, dtype=float)
    counted /= 204.8
    assert np.array_equal(row_times(3000, 204.8)[1000:2000], counted[1000:2000])


@pytest.mark.parametrize("collect", [1, 1 << 20])
@pytest.mark.parametrize("clock", ["regular", "jittered", "rounded", "two steps", "irregular"])
def test_the_median_step_found_block_by_block_is_np_median_of_every_step(spill, rng, clock, collect):
    n = 20_001 if clock != "two steps" else 20_000
    steps = {"regular": np.full(n, 0.01), "jittered": 0.01 + rng.normal(0, 1e-5, n),
             "rounded": np.round(0.01 + rng.normal(0, 1e-5, n), 6), "two steps": rng.choice([0.01, 0.0100001], n),
             "irregular": rng.exponential(0.01, n)}[clock]
    t = np.cumsum(steps)
    assert streamed_median_step(spilled(t, spill), rows=999, collect=collect) == float(np.median(np.diff(t)))


def write_csv(path, t, acc, temp=None, gyro=None, header="t,ax,ay,az", meta=("units: g",)):
    cols = [t[:, None], acc] + ([temp[:, None]] if temp is not None else []) + ([gyro] if gyro is not None else [])
    with open(path, "w") as f:
        f.write("".join(f"# {m}\n" for m in meta) + header + "\n")
        np.savetxt(f, np.hstack(cols), delimiter=",", fmt="%.9g")


def same_recording(mem, disk) -> None:
    assert isinstance(disk, StreamedRecording)
    for name in ("t", "acc", "temp", "gyro"):
        a, b = getattr(mem, name), getattr(disk, name)
        assert (a is None) == (b is None), name
        if a is not None:
            assert np.array_equal(a, np.asarray(b)), name
    assert (mem.units, mem.lsb_per_g, mem.gravity, mem.sha256, mem.source, mem.rate_hz, mem.metadata) == (
        disk.units, disk.lsb_per_g, disk.gravity, disk.sha256, disk.source, disk.rate_hz, disk.metadata)


def test_a_file_read_onto_disk_is_the_recording_read_into_memory_temperature_and_gyroscope_too(tmp_path, spill, rng):
    rec, _ = simulate_recording(rate_hz=200, duration_s=120, seed=2, env=Environment(temp_rise=4.0, temp_tau_s=60))
    gyro = rng.normal(0, 0.1, (len(rec), 3))
    path = tmp_path / "s.csv"
    write_csv(path, rec.t, rec.acc, rec.temp, gyro, header="t,ax,ay,az,temp,gx,gy,gz")
    same_recording(read_session(path, extra_columns=False), read_session_streamed(path, spill, chunk_bytes=1 << 14))


@pytest.mark.parametrize("how", ["a clock in ms", "no time column", "an unterminated last line"])
def test_each_way_of_giving_the_time_reads_the_same_onto_disk(tmp_path, spill, how):
    rec, _ = simulate_recording(rate_hz=100, duration_s=60, seed=1)
    path = tmp_path / "s.csv"
    options = {}
    if how == "a clock in ms":
        write_csv(path, rec.t * 1000, rec.acc, header="time_ms,ax,ay,az")
    elif how == "no time column":
        write_csv(path, rec.acc[:, 0], rec.acc[:, 1:], header="ax,ay,az")
        options = {"rate_hz": 100.0}
    else:
        write_session(path, rec)
        path.write_bytes(path.read_bytes() + b"99.99,0.1,0.2")  # a crash mid-line: dropped with a warning
    with warnings.catch_warnings(record=True) as mem_warnings:
        warnings.simplefilter("always")
        mem = read_session(path, extra_columns=False, **options)
    with warnings.catch_warnings(record=True) as disk_warnings:
        warnings.simplefilter("always")
        disk = read_session_streamed(path, spill, chunk_bytes=1 << 12, **options)
    same_recording(mem, disk)
    assert [str(w.message) for w in disk_warnings] == [str(w.message) for w in mem_warnings]


def test_a_file_whose_rows_only_memory_can_drop_is_read_into_memory_and_warned_about_once(tmp_path, spill):
    rec, _ = simulate_recording(rate_hz=100, duration_s=30, seed=1)
    acc = rec.acc.copy()
    acc[500, 1] = np.nan
    path = tmp_path / "s.csv"
    write_csv(path, rec.t, acc)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        got = read_session_streamed(path, spill, skip_bad_rows=True)
    assert not isinstance(got, StreamedRecording) and len(got) == len(rec) - 1
    assert len([w for w in caught if "non-finite" in str(w.message)]) == 1
    assert spill.open_files == 0  # what was written before the fallback is freed


def test_a_spill_leaves_no_file_behind_even_while_open(tmp_path, rng):
    spill = Spill(tmp_path)
    arr = spilled(rng.normal(size=(100, 3)), spill)
    assert not list(tmp_path.iterdir()) and len(arr[0:100]) == 100  # anonymous files: gone if the process dies
    spill.close()
    with pytest.raises((OSError, ValueError)):
        arr[0:10]


def test_a_spill_is_never_made_in_a_file_system_kept_in_memory(monkeypatch, tmp_path):
    from calib_engine.sessions import spill as spill_module

    monkeypatch.delenv("ACCELCAL_SPILL_DIR", raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))
    monkeypatch.setattr(spill_module, "_file_system", lambda folder: "tmpfs")
    assert spill_module.spill_folder() == str(tmp_path / "cache" / "accelcal")
    monkeypatch.setenv("ACCELCAL_SPILL_DIR", str(tmp_path / "mine"))
    assert spill_module.spill_folder() == str(tmp_path / "mine")


def test_a_file_that_cannot_be_read_raises_the_in_memory_error_after_its_warnings(tmp_path, spill):
    path = tmp_path / "s.csv"
    path.write_text("# units: g\nt,ax,ay,az\n" + "".join(f"{i / 100},0,0,1\n" for i in range(300))
                    + "1.0,0,0,1\n3.5,0")  # a time going backwards, and a last line cut short (warned)
    with warnings.catch_warnings(record=True) as caught, pytest.raises(InputError) as mem_error:
        warnings.simplefilter("always")
        read_session(path, extra_columns=False)
    with warnings.catch_warnings(record=True) as caught_disk, pytest.raises(InputError) as disk_error:
        warnings.simplefilter("always")
        read_session_streamed(path, spill)
    assert "time goes backwards" in str(disk_error.value) and str(disk_error.value) == str(mem_error.value)
    assert caught and [str(w.message) for w in caught_disk] == [str(w.message) for w in caught]
