"""AccelCal binary frames: a small, documented, resynchronising wire format for fast boards.

Frame layout (all multi-byte fields little-endian)::

    offset  size  field
    0       2     sync      0xA5 0x5A
    2       1     length    L = number of payload bytes (6, 8, 10 or 12; fixed by type)
    3       1     type      0x10 | flags   bit0: temperature present, bit1: timestamp present
    4       L     payload   int16 ax, ay, az (raw counts)
                            [int16 temperature, 0.01 degC per count]   (flag bit0)
                            [uint32 device timestamp, microseconds]      (flag bit1)
    4+L     2     CRC-16/CCITT-FALSE (poly 0x1021, init 0xFFFF, no reflection, no final xor)
                  over bytes 2 .. 4+L-1 (length, type, payload), sent low byte first

So a frame is 12, 14, 16 or 18 bytes: at 1 kHz with everything, 18 kB/s (fits 230400 baud).
Types 0x10..0x13 are the only ones defined; anything else is a bad header. The decoder finds
every sync pair, checks header and CRC for all candidates at once (numpy), keeps the valid
frames that do not overlap, and counts what it skipped: a corrupted or cut frame costs exactly
that frame, and decoding resumes at the next sync. An incomplete frame at the end of a chunk
stays buffered until the rest arrives. The timestamp is unwrapped across its 2^32 us (71 min)
roll-over; a frame sent without one (type 0x10/0x11 among timed frames) gets NaN device time
and the others keep theirs. The same payload (without sync, length, type and CRC) is what the default HID
report layout carries (see ``hid_layout.py``).

``devices/firmware/accelcal_frame.c`` is the portable C encoder of these frames.
"""

from __future__ import annotations

import binascii

import struct

import numpy as np

from devices.parsers.common import BAD_CRC, BAD_HEADER, GARBAGE, PARTIAL_AT_LOSS, FrameParser, Parsed

SYNC = b"\xa5\x5a"
TYPE_BASE = 0x10
FLAG_TEMP = 0x01
FLAG_TIME = 0x02
PAYLOAD_LEN = {0x10: 6, 0x11: 8, 0x12: 10, 0x13: 12}
OVERHEAD = 6  # sync 2 + length 1 + type 1 + CRC 2
MAX_FRAME = OVERHEAD + 12
TEMP_SCALE = 0.01  # degC per count
TIME_SCALE = 1e-6  # seconds per count


def _crc_table() -> np.ndarray:
    table = np.zeros(256, dtype=np.uint16)
    for i in range(256):
        crc = i << 8
        for _ in range(8):
            crc = ((crc << 1) ^ 0x1021) if crc & 0x8000 else (crc << 1)
        table[i] = crc & 0xFFFF
    return table


CRC_TABLE = _crc_table()


def crc16(data: bytes) -> int:
    """CRC-16/CCITT-FALSE of ``data`` (``crc16(b"123456789") == 0x29B1``): ``binascii.crc_hqx``
    from 0xFFFF is that CRC, in C (about 15x a Python table loop)."""
    return binascii.crc_hqx(data, 0xFFFF)


def crc16_rows(rows: np.ndarray) -> np.ndarray:
    """CRC-16/CCITT-FALSE of every row of a (m, k) uint8 matrix, vectorised over rows."""
    crc = np.full(rows.shape[0], 0xFFFF, dtype=np.uint32)
    for j in range(rows.shape[1]):
        idx = ((crc >> 8) ^ rows[:, j]) & 0xFF
        crc = ((crc << 8) & 0xFFFF) ^ CRC_TABLE[idx]
    return crc.astype(np.uint16)


def encode_frame(acc, temp_c: float | None = None, timestamp_us: int | None = None) -> bytes:
    """One frame for raw counts ``acc`` (3 ints), optional temperature (degC) and timestamp (us)."""
    ftype = TYPE_BASE | (FLAG_TEMP if temp_c is not None else 0) | (FLAG_TIME if timestamp_us is not None else 0)
    payload = struct.pack("<hhh", *(int(v) for v in acc))
    if temp_c is not None:
        payload += struct.pack("<h", int(round(temp_c / TEMP_SCALE)))
    if timestamp_us is not None:
        payload += struct.pack("<I", int(timestamp_us) & 0xFFFFFFFF)
    body = bytes([len(payload), ftype]) + payload
    return SYNC + body + struct.pack("<H", crc16(body))


def encode_frames(acc: np.ndarray, temp_c: np.ndarray | None = None, timestamp_us: np.ndarray | None = None) -> bytes:
    """Frames for many samples at once (vectorised; what the simulator and benchmark use).

    ``acc`` (n, 3) raw counts (clipped to int16), ``temp_c`` (n,) degC, ``timestamp_us`` (n,).
    """
    acc = np.clip(np.rint(np.asarray(acc, dtype=float)), -32768, 32767).astype("<i2").reshape(-1, 3)
    n = len(acc)
    ftype = TYPE_BASE | (FLAG_TEMP if temp_c is not None else 0) | (FLAG_TIME if timestamp_us is not None else 0)
    plen = PAYLOAD_LEN[ftype]
    body = np.zeros((n, 2 + plen), dtype=np.uint8)
    body[:, 0] = plen
    body[:, 1] = ftype
    body[:, 2:8] = acc.view(np.uint8).reshape(n, 6)
    col = 8
    if temp_c is not None:
        tc = np.clip(np.rint(np.asarray(temp_c, dtype=float) / TEMP_SCALE), -32768, 32767).astype("<i2")
        body[:, col : col + 2] = tc.view(np.uint8).reshape(n, 2)
        col += 2
    if timestamp_us is not None:
        ts = (np.asarray(timestamp_us, dtype=np.int64) & 0xFFFFFFFF).astype("<u4")
        body[:, col : col + 4] = ts.view(np.uint8).reshape(n, 4)
    crc = crc16_rows(body).astype("<u2")
    frames = np.empty((n, OVERHEAD + plen), dtype=np.uint8)
    frames[:, 0] = 0xA5
    frames[:, 1] = 0x5A
    frames[:, 2 : 4 + plen] = body
    frames[:, 4 + plen :] = crc.view(np.uint8).reshape(n, 2)
    return frames.tobytes()


class BinaryParser(FrameParser):
    """Decoder of AccelCal binary frames (see the module docstring), in raw counts.

    ``lsb_per_g`` is what the board's range gives (e.g. 16384 for an MPU-6050 at +-2 g); it is
    passed through to the session file so that counts can be converted later.
    """

    name = "binary"

    def __init__(self, lsb_per_g: float | None = None, units: str | None = "counts"):
        super().__init__(units or "counts", lsb_per_g)
        self._buf = b""
        self._last_ts: int | None = None
        self._wraps = 0
        self.valid_frames = 0

    def discard_partial(self) -> None:
        if self._buf:
            self.rejects.add(PARTIAL_AT_LOSS, self._buf[:60])
            self.rejects.garbage_bytes += len(self._buf)
        self._buf = b""

    def finish(self) -> Parsed:
        if self._buf:
            self.rejects.add(PARTIAL_AT_LOSS, self._buf[:60])
            self.rejects.garbage_bytes += len(self._buf)
        self._buf = b""
        return Parsed.empty()

    def feed(self, data: bytes) -> Parsed:
        buf = self._buf + data if self._buf else bytes(data)
        n = len(buf)
        if n < 4:
            self._buf = buf
            return Parsed.empty()
        b = np.frombuffer(buf, dtype=np.uint8)
        cand = np.flatnonzero((b[:-1] == 0xA5) & (b[1:] == 0x5A))
        # Candidates whose header is not yet complete are kept for the next chunk.
        header_ok = cand + 4 <= n
        c = cand[header_ok]
        plen = b[np.minimum(c + 2, n - 1)].astype(np.int64)
        ftype = b[np.minimum(c + 3, n - 1)]
        expected = np.zeros(256, dtype=np.int64)
        for k, v in PAYLOAD_LEN.items():
            expected[k] = v
        good_header = (expected[ftype] == plen) & (plen > 0)
        total = plen + OVERHEAD
        complete = good_header & (c + total <= n)
        incomplete = good_header & ~complete
        # CRC check of all complete candidates, grouped by payload length.
        valid = np.zeros(len(c), dtype=bool)
        for L in np.unique(plen[complete]):
            sel = np.flatnonzero(complete & (plen == L))
            starts = c[sel]
            idx = starts[:, None] + 2 + np.arange(L + 4)
            rows = b[idx]
            body = rows[:, : L + 2]
            got = rows[:, L + 2].astype(np.uint16) | (rows[:, L + 3].astype(np.uint16) << 8)
            valid[sel] = crc16_rows(body) == got
        vpos = c[valid]
        vend = vpos + total[valid]
        # Keep non-overlapping frames, earliest first (a false sync inside a payload that also
        # passes the CRC, 1 in 65536 of them, is the only way two valid candidates overlap).
        if len(vpos) > 1 and np.any(vpos[1:] < vend[:-1]):
            keep = np.zeros(len(vpos), dtype=bool)
            nxt = -1
            for i, (p, e) in enumerate(zip(vpos.tolist(), vend.tolist())):
                if p >= nxt:
                    keep[i] = True
                    nxt = e
            vpos, vend = vpos[keep], vend[keep]
            valid_idx = np.flatnonzero(valid)[keep]
        else:
            valid_idx = np.flatnonzero(valid)
        consumed = int(vend[-1]) if len(vend) else 0
        # Where does the retained tail start? At the first incomplete candidate after the last
        # good frame (or a lone trailing 0xA5), else everything is consumed.
        tail_start = n
        inc = c[incomplete]
        inc = inc[inc >= consumed]
        pending_hdr = cand[~header_ok]
        pending_hdr = pending_hdr[pending_hdr >= consumed]
        for arr in (inc, pending_hdr):
            if len(arr):
                tail_start = min(tail_start, int(arr[0]))
        if tail_start == n and b[-1] == 0xA5:
            tail_start = n - 1
        tail_start = max(tail_start, consumed)
        self._count_damage(c, good_header, complete, valid, vpos, vend, consumed, tail_start, buf)
        self._buf = buf[tail_start:]
        if not len(vpos):
            return Parsed.empty()
        return self._decode(b, vpos, plen[valid_idx], ftype[valid_idx])

    def _count_damage(self, c, good_header, complete, valid, vpos, vend, consumed, tail_start, buf) -> None:
        """Count bad candidates and skipped bytes that no accepted frame covers."""
        # Coverage of accepted frames: a candidate inside one is just payload that looks like sync.
        if len(vpos):
            k = np.searchsorted(vpos, c, side="right") - 1
            inside = (k >= 0) & (c < vend[np.maximum(k, 0)])
        else:
            inside = np.zeros(len(c), dtype=bool)
        region = c < tail_start
        bad_hdr = region & ~inside & ~good_header
        bad_crc = region & ~inside & complete & ~valid
        nh, nc = int(bad_hdr.sum()), int(bad_crc.sum())
        if nh:
            p = int(c[bad_hdr][0])
            self.rejects.add(BAD_HEADER, buf[p : p + 8], nh)
        if nc:
            p = int(c[bad_crc][0])
            self.rejects.add(BAD_CRC, buf[p : p + MAX_FRAME], nc)
        # Runs of bytes not covered by any accepted frame, before the retained tail. A run that
        # holds a bad candidate is already counted by it; a run without one is line noise.
        run_start = np.concatenate([[0], vend]).astype(np.int64)
        run_end = np.concatenate([vpos, [tail_start]]).astype(np.int64)
        gaps = run_end > run_start
        if gaps.any():
            run_start, run_end = run_start[gaps], run_end[gaps]
            self.rejects.garbage_bytes += int((run_end - run_start).sum())
            bad = np.sort(c[bad_hdr | bad_crc])
            n_bad = np.searchsorted(bad, run_end) - np.searchsorted(bad, run_start)
            noise = int((n_bad == 0).sum())
            if noise:
                p = int(run_start[n_bad == 0][0])
                self.rejects.add(GARBAGE, buf[p : p + 16], noise)

    def _decode(self, b: np.ndarray, pos: np.ndarray, plen: np.ndarray, ftype: np.ndarray) -> Parsed:
        m = len(pos)
        acc = np.empty((m, 3))
        temp = np.full(m, np.nan)
        dev_raw = np.full(m, -1, dtype=np.int64)
        for L in np.unique(plen):
            sel = np.flatnonzero(plen == L)
            rows = b[pos[sel][:, None] + 4 + np.arange(L)]
            acc[sel] = rows[:, :6].copy().view("<i2").reshape(-1, 3)
            ft = int(ftype[sel[0]])
            col = 6
            if ft & FLAG_TEMP:
                temp[sel] = rows[:, 6:8].copy().view("<i2").reshape(-1) * TEMP_SCALE
                col = 8
            if ft & FLAG_TIME:
                dev_raw[sel] = rows[:, col : col + 4].copy().view("<u4").reshape(-1)
        self.valid_frames += m
        self.samples += m
        dev = None
        timed = dev_raw >= 0
        if timed.all():
            dev = self._unwrap(dev_raw) * TIME_SCALE
        elif timed.any():  # a frame without a timestamp keeps the others' device time
            dev = np.full(m, np.nan)
            dev[timed] = self._unwrap(dev_raw[timed]) * TIME_SCALE
        return Parsed(acc, temp, dev)

    def _unwrap(self, ts: np.ndarray) -> np.ndarray:
        prev = np.concatenate([[self._last_ts if self._last_ts is not None else ts[0]], ts[:-1]])
        wraps = np.cumsum((ts - prev) < -(1 << 31))
        out = ts + (self._wraps + wraps) * (1 << 32)
        self._wraps += int(wraps[-1])
        self._last_ts = int(ts[-1])
        return out.astype(float)
