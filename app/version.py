"""The installed version of AccelCal, looked up only when asked (the lookup costs more than the CLI's parser)."""

from __future__ import annotations

import importlib
import os


def version() -> str:
    from importlib import metadata  # only for --version: it costs more than the whole parser

    try:
        return metadata.version("accelcal")
    except metadata.PackageNotFoundError:  # running from a source tree that was never installed
        return "0+unknown"
