"""Binary frames, as sentences: layout, CRC, resynchronisation, buffering, timestamps."""

import struct

import numpy as np
import pytest

from devices.parsers import BinaryParser, Parsed, crc16, encode_frame, encode_frames
from devices.parsers.binary import SYNC
from devices.timing import Timestamper


def frames(n=20, seed=0, temp=True, ts=True):
    rng = np.random.default_rng(seed)
    acc = rng.integers(-32768, 32768, (n, 3))
    t = np.round(rng.normal(25, 2, n), 2) if temp else None
    us = (np.arange(n) * 1000 + 5) if ts else None
    return acc, t, us, encode_frames(acc, t, us)


def test_crc_is_ccitt_false():
    assert crc16(b"123456789") == 0x29B1


def test_a_frame_is_sync_length_type_payload_crc():
    f = encode_frame([1, -2, 3], 25.5, 1000)
    assert f[:2] == SYNC and f[2] == 12 and f[3] == 0x13 and len(f) == 18
    assert struct.unpack("<hhhhI", f[4:16]) == (1, -2, 3, 2550, 1000)
    assert struct.unpack("<H", f[16:])[0] == crc16(f[2:16])


@pytest.mark.parametrize("temp, ts", [(False, False), (True, False), (False, True), (True, True)])
def test_every_frame_type_round_trips(temp, ts):
    acc, t, us, data = frames(temp=temp, ts=ts)
    got = BinaryParser().feed(data)
    np.testing.assert_array_equal(got.acc, acc)
    if temp:
        np.testing.assert_allclose(got.temp, t, atol=1e-9)
    else:
        assert np.isnan(got.temp).all()
    if ts:
        np.testing.assert_allclose(got.device_t, us * 1e-6)
    else:
        assert got.device_t is None


def test_the_vectorised_encoder_matches_the_single_frame_encoder():
    acc, t, us, data = frames(5)
    assert data == b"".join(encode_frame(acc[i], t[i], int(us[i])) for i in range(5))


@pytest.mark.parametrize("chunk", [1, 2, 5, 17, 18, 19, 1000])
def test_frames_split_anywhere_across_chunks_all_arrive(chunk):
    acc, _, _, data = frames(50)
    p = BinaryParser()
    got = Parsed.join([p.feed(data[i : i + chunk]) for i in range(0, len(data), chunk)])
    np.testing.assert_array_equal(got.acc, acc)
    assert p.rejects.total == 0


def test_an_incomplete_trailing_frame_stays_buffered():
    acc, _, _, data = frames(3)
    p = BinaryParser()
    assert len(p.feed(data[:-5])) == 2
    assert len(p.feed(data[-5:])) == 1


def test_a_bad_crc_drops_exactly_that_frame_and_is_counted():
    acc, _, _, data = frames(10)
    bad = bytearray(data)
    bad[18 * 4 + 7] ^= 0x10
    p = BinaryParser()
    got = p.feed(bytes(bad))
    np.testing.assert_array_equal(got.acc, np.delete(acc, 4, axis=0))
    assert p.rejects["bad CRC"] == 1


def test_garbage_between_frames_is_skipped_and_counted_in_bytes():
    acc, _, _, data = frames(4)
    noisy = b"\x00\x01\xa5" + data[:36] + b"noise!" + data[36:]
    p = BinaryParser()
    got = p.feed(noisy)
    np.testing.assert_array_equal(got.acc, acc)
    assert p.rejects.garbage_bytes == 9
    assert p.rejects["garbage bytes between frames"] == 2


def test_a_cut_frame_costs_only_itself_and_decoding_resumes_at_the_next_sync():
    acc, _, _, data = frames(6)
    cut = data[: 18 * 2 + 9] + data[18 * 3 :]  # frame 2 lost its second half
    got = BinaryParser().feed(cut)
    np.testing.assert_array_equal(got.acc, np.delete(acc, 2, axis=0))


def test_sync_bytes_inside_a_payload_do_not_confuse_the_decoder():
    acc = np.array([[0x5AA5, 0x5AA5, 0x5AA5]] * 4)  # little-endian bytes A5 5A: a sync pair
    data = encode_frames(acc)
    got = BinaryParser().feed(data)
    np.testing.assert_array_equal(got.acc, acc)


def test_random_corruption_never_crashes_and_keeps_every_intact_frame():
    acc, _, _, data = frames(2000, seed=3)
    rng = np.random.default_rng(4)
    buf = bytearray(data)
    hit = rng.choice(2000, 100, replace=False)
    for i in hit:
        buf[18 * i + int(rng.integers(2, 18))] ^= int(rng.integers(1, 256))
    p = BinaryParser()
    got = Parsed.join([p.feed(bytes(buf[i : i + 333])) for i in range(0, len(buf), 333)])
    np.testing.assert_array_equal(got.acc, np.delete(acc, np.sort(hit), axis=0))
    assert p.rejects["bad CRC"] + p.rejects["bad frame header"] >= 100


def test_the_microsecond_timestamp_unwraps_at_2_to_the_32():
    us = np.array([2**32 - 2000, 2**32 - 1000, 0, 1000]) % 2**32
    data = encode_frames(np.zeros((4, 3)), None, us)
    got = BinaryParser().feed(data)
    np.testing.assert_allclose(np.diff(got.device_t), 1e-3)


def test_one_frame_without_a_timestamp_keeps_device_time_for_the_rest_of_its_batch():
    acc, _, us, _ = frames(10)
    data = b"".join(encode_frame(acc[i], None, None if i == 4 else int(us[i])) for i in range(10))
    got = BinaryParser().feed(data)
    assert got.device_t is not None and np.isnan(got.device_t[4])
    np.testing.assert_allclose(np.delete(got.device_t, 4), np.delete(us, 4) * 1e-6)
    # ... and the stream's times keep the device's spacing around it
    t = Timestamper().assign(len(got), 1.0, got.device_t)
    np.testing.assert_allclose(np.diff(t), 1e-3, atol=1e-12)
