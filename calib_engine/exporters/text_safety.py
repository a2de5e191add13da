"""Escaping for the strings an export copies out of a calibration file (which is untrusted input).

Every value an exporter writes is a number it formatted, an identifier it built from a whitelist,
or a string passed through one of these functions for that format. They keep printable ASCII
(space to ``~``) as it is and write everything else as a visible escape, so the output can hold
no line break of any kind (``\\n \\r \\v \\f``, U+0085, U+2028/9), no NUL or other C0/C1 control,
no bidi control or invisible character (Trojan Source, CVE-2021-42574), and no byte that is not
UTF-8 (a lone surrogate becomes ``\\ud800``). A backslash is doubled so that an escape in the
output always means an escape in the input. Long strings are cut, saying how much was cut.
"""

from __future__ import annotations

import math

MAX_TEXT = 160  # characters of one input string kept in a comment or text field

_FORMULA_START = ("=", "+", "-", "@")  # what makes a spreadsheet read a CSV cell as a formula (OWASP)


def ascii_escape(text: object, max_len: int = MAX_TEXT) -> str:
    """``text`` as printable ASCII: other characters as ``\\xNN``/``\\uNNNN``/``\\UNNNNNNNN``.

    Cut to ``max_len`` input characters (``...(+N chars)`` says how many were dropped), so a
    5000-character device id cannot push a parameter file's real lines out of sight.
    """
    s = "" if text is None else str(text)
    cut = len(s) - max_len if len(s) > max_len else 0
    if cut:
        s = s[:max_len]
    out = []
    for ch in s:
        o = ord(ch)
        if ch == "\\":
            out.append("\\\\")
        elif 0x20 <= o <= 0x7E:
            out.append(ch)
        elif o <= 0xFF:
            out.append(f"\\x{o:02x}")
        elif o <= 0xFFFF:
            out.append(f"\\u{o:04x}")
        else:
            out.append(f"\\U{o:08x}")
    if cut:
        out.append(f"...(+{cut} chars)")
    return "".join(out)


def comment_text(text: object, max_len: int = MAX_TEXT) -> str:
    """Text for a ``#`` line comment (ArduPilot .param, QGC .params, YAML): one line, ASCII only.

    A ``#`` comment ends only at a line break, and ``ascii_escape`` leaves none, so the text can
    neither end the comment nor start a parameter line.
    """
    return ascii_escape(text, max_len)


def safe_line(line: str) -> str:
    """``line`` unchanged when it is one line of printable ASCII (text we built from escaped
    parts); anything else is a bug in the exporter, so it raises instead of writing it."""
    if not all(0x20 <= ord(ch) <= 0x7E for ch in line):
        raise ValueError(f"internal error: an export line holds a control or non-ASCII character: {ascii(line)[:80]}")
    return line


def yaml_string(text: object, max_len: int = MAX_TEXT) -> str:
    """A YAML double-quoted scalar (YAML 1.1 and 1.2): printable ASCII plus ``\\"``, ``\\\\``,
    ``\\xNN``, ``\\uNNNN`` and ``\\UNNNNNNNN`` escapes, all of which YAML defines, so the value
    parses back as the (cut) input string and can never become a key, a list or a tag."""
    return '"' + ascii_escape(text, max_len).replace('"', '\\"') + '"'


_YAML_ESCAPES = {"0": "\0", "a": "\a", "b": "\b", "t": "\t", "n": "\n", "v": "\v", "f": "\f", "r": "\r",
                 "e": "\x1b", " ": " ", '"': '"', "/": "/", "\\": "\\", "N": "\x85", "_": "\xa0",
                 "L": "\u2028", "P": "\u2029"}
_HEX_LEN = {"x": 2, "u": 4, "U": 8}


def yaml_unquote(body: str) -> str:
    """The string a YAML double-quoted scalar's body (between the quotes) stands for."""
    out, i = [], 0
    while i < len(body):
        ch = body[i]
        if ch != "\\" or i + 1 >= len(body):
            out.append(ch)
            i += 1
            continue
        code = body[i + 1]
        if code in _HEX_LEN:
            digits = body[i + 2:i + 2 + _HEX_LEN[code]]
            try:
                out.append(chr(int(digits, 16)))
            except ValueError:
                raise ValueError(f"bad escape \\{code}{digits} in a quoted string") from None
            i += 2 + _HEX_LEN[code]
        elif code in _YAML_ESCAPES:
            out.append(_YAML_ESCAPES[code])
            i += 2
        else:
            raise ValueError(f"unknown escape \\{code} in a quoted string")
    return "".join(out)


def csv_text(text: object, max_len: int = MAX_TEXT) -> str:
    """A CSV text cell: one line of printable ASCII, and never read as a spreadsheet formula
    (a cell starting with ``= + - @`` gets a leading ``'``, as OWASP advises for CSV injection)."""
    s = ascii_escape(text, max_len)
    return "'" + s if s.startswith(_FORMULA_START) else s


def finite_number(value: object) -> float | None:
    """``value`` as a finite float when it is a real number (not a bool, not text), else None."""
    if isinstance(value, (bool, str, bytes)) or value is None:
        return None
    try:
        x = float(value)  # ints, floats and numpy scalars
    except (TypeError, ValueError):
        return None
    return x if math.isfinite(x) else None
