"""Deliberate damage to a sample stream, to show that the parsers lose only what was damaged.

Applied per sample record (one text line or one binary frame) with the given probabilities:

- ``garbage``: insert 1-8 bytes of line noise before the record (text: bytes 0x80-0xFF, so
  the noise merges with that line and spoils it; binary: any bytes, which the resync skips, so
  the frame survives unless the noise itself is taken for a frame, 1 in 65536).
- ``cut``: the record loses its end (text: everything after the first delimiter, line ending
  included, so this line and the next merge into one bad line; binary: the last 1..L bytes).
- ``crc`` (binary only): one bit of the payload or CRC is flipped.

``inject`` returns the bytes to send and which records were damaged, so a test (or the
``accelcal sim --faults`` log) knows exactly what the receiver must drop.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass
class FaultInjector:
    garbage: float = 0.0
    cut: float = 0.0
    crc: float = 0.0
    seed: int = 0
    counts: dict = field(default_factory=lambda: {"garbage": 0, "cut": 0, "crc": 0})

    def __post_init__(self) -> None:
        for name in ("garbage", "cut", "crc"):
            p = getattr(self, name)
            if not 0.0 <= p <= 1.0:
                raise ValueError(f"fault probability {name}={p} must be within 0..1")
        self._rng = np.random.default_rng(self.seed)
        self._spoil_next = False

    @classmethod
    def parse(cls, spec: str | None, seed: int = 0) -> "FaultInjector | None":
        """``"garbage=0.01,cut=0.005,crc=0.01"`` -> an injector (None for an empty spec)."""
        if not spec:
            return None
        kw: dict = {}
        for part in spec.split(","):
            key, sep, value = part.strip().partition("=")
            if not sep or key not in ("garbage", "cut", "crc", "seed"):
                raise ValueError(f"fault {part!r}: expected garbage=P, cut=P, crc=P or seed=N")
            kw[key] = int(value) if key == "seed" else float(value)
        kw.setdefault("seed", seed)
        return cls(**kw)

    @property
    def active(self) -> bool:
        return self.garbage > 0 or self.cut > 0 or self.crc > 0

    def inject(self, records: list[bytes], binary: bool) -> tuple[bytes, np.ndarray]:
        """The damaged byte stream for ``records`` and a mask of the records it spoiled."""
        n = len(records)
        damaged = np.zeros(n, dtype=bool)
        if not n:
            return b"", damaged
        rng = self._rng
        g = rng.random(n) < self.garbage
        c = rng.random(n) < self.cut
        x = (rng.random(n) < self.crc) if binary else np.zeros(n, dtype=bool)
        out = bytearray()
        for i, rec in enumerate(records):
            if self._spoil_next:
                damaged[i] = True  # merged with the cut line before it
                self._spoil_next = False
            if g[i]:
                k = int(rng.integers(1, 9))
                noise = rng.integers(0 if binary else 0x80, 256, k).astype(np.uint8).tobytes()
                out += noise
                self.counts["garbage"] += 1
                if not binary:
                    damaged[i] = True
            if x[i]:
                b = bytearray(rec)
                pos = int(rng.integers(4, len(b)))
                b[pos] ^= 1 << int(rng.integers(0, 8))
                rec = bytes(b)
                damaged[i] = True
                self.counts["crc"] += 1
            if c[i]:
                if binary:
                    rec = rec[: int(rng.integers(4, len(rec)))]
                else:
                    first = min((p for p in (rec.find(b","), rec.find(b"\t"), rec.find(b" ")) if p > 0), default=-1)
                    if first < 0:
                        out += rec
                        continue
                    rec = rec[: first + 1]
                    self._spoil_next = True
                damaged[i] = True
                self.counts["cut"] += 1
            out += rec
        return bytes(out), damaged
