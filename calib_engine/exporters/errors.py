"""The one error every exporter raises for an export that cannot be made as asked."""

from __future__ import annotations


class ExportError(ValueError):
    """An export that cannot be made: unknown format, a bad option, missing unit information, or
    values the consumer would refuse (the message says which, and the option that fixes it)."""
