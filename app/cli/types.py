"""argparse types shared by the subcommands: a bad number is a usage error (exit 2) naming the
option, before a file or a device is opened. No numpy: the CLI's start-up stays light."""

from __future__ import annotations

import argparse
import math


def number(kind=float, low: float | None = None, strict: bool = True, high: float | None = None):
    """An argparse type: a number of ``kind`` above ``low`` (or at least it, with strict=False)
    and at most ``high``, so a bad value is a usage error (exit 2) before any work is done."""

    def parse(text: str):
        try:
            value = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not {'an integer' if kind is int else 'a number'}") from None
        if kind is float and not math.isfinite(value):
            raise argparse.ArgumentTypeError(f"{text!r} is not a finite number")
        if low is not None and (value <= low if strict else value < low):
            raise argparse.ArgumentTypeError(f"{text} must be {'>' if strict else '>='} {low:g}")
        if high is not None and value > high:
            raise argparse.ArgumentTypeError(f"{text} must be <= {high:g}")
        return value

    parse.__name__ = kind.__name__  # argparse names the type in its messages
    return parse


POSITIVE = number(float, 0.0)
NON_NEGATIVE = number(float, 0.0, strict=False)


def noise(text: str) -> float | tuple[float, float, float]:
    """An argparse type for a noise level: one positive finite number, or three (x, y, z)
    separated by commas; anything else is a usage error (exit 2) naming the value."""
    parts = [s.strip() for s in text.split(",")]
    if len(parts) not in (1, 3):
        raise argparse.ArgumentTypeError(f"{text!r}: give one noise level, or three (x,y,z) separated by commas")
    values = tuple(POSITIVE(s) for s in parts)
    return values[0] if len(values) == 1 else values  # type: ignore[return-value]


noise.__name__ = "noise"
NOISE = noise


def text(value: str) -> str:
    """An argparse type for a free-text option stored in records and files (--device,
    --operator, --station): valid UTF-8. On POSIX, argv bytes that are not UTF-8 arrive as lone
    surrogates (surrogateescape) that no file, store or terminal can encode: a usage error
    (exit 2) naming the option and the byte, instead of a UnicodeEncodeError later."""
    try:
        value.encode("utf-8")
    except UnicodeEncodeError as e:
        bad = value[e.start]
        byte = f"byte 0x{ord(bad) - 0xDC00:02x}" if 0xDC80 <= ord(bad) <= 0xDCFF else f"{bad!r}"
        raise argparse.ArgumentTypeError(f"not valid UTF-8 text ({byte} at character {e.start + 1}): "
                                         "give it in UTF-8") from None  # fmt: skip
    return value


text.__name__ = "text"
TEXT = text
