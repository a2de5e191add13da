"""Sample batches: what parsers produce and what streams hand to consumers.

A :class:`Samples` batch holds ``t`` (n,) seconds, ``acc`` (n, 3) and ``temp`` (n,) (NaN where the
device sent no temperature), in the ``units`` the device speaks (``"g"``, ``"m/s^2"`` or
``"counts"`` with ``lsb_per_g`` when known).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class Samples:
    """A batch of accelerometer samples, oldest first."""

    t: np.ndarray
    acc: np.ndarray
    temp: np.ndarray
    units: str = "g"
    lsb_per_g: float | None = None

    def __len__(self) -> int:
        return len(self.t)

    @property
    def has_temp(self) -> bool:
        """True when at least one sample carries a temperature."""
        return bool(len(self.temp)) and bool(np.isfinite(self.temp).any())

    @classmethod
    def empty(cls, units: str = "g", lsb_per_g: float | None = None) -> "Samples":
        return cls(np.empty(0), np.empty((0, 3)), np.empty(0), units, lsb_per_g)

    @classmethod
    def concat(cls, batches: "list[Samples]") -> "Samples":
        """One batch holding all of ``batches`` in order (units taken from the first)."""
        if not batches:
            return cls.empty()
        first = batches[0]
        return cls(
            np.concatenate([b.t for b in batches]),
            np.concatenate([b.acc for b in batches]).reshape(-1, 3),
            np.concatenate([b.temp for b in batches]),
            first.units,
            first.lsb_per_g,
        )
