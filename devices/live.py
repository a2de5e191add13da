"""The live hook for ``accelcal calibrate URL``: open a device and hand out sample batches until
a stop condition, so the caller (the lead's ``app.cli_calibrate``) can detect rests as it goes.

::

    from devices.live import live_batches, record_live

    for batch in live_batches("sim://?rate=200", duration=120, until=enough_poses):
        detector.feed(batch.t, batch.acc)          # Samples: t, acc (n,3), temp, units, lsb_per_g

    rec = record_live("serial:///dev/ttyACM0", duration=60, until=enough_poses)  # -> Recording

``until(batch) -> bool`` is called after each batch is yielded; True stops. The stream is
closed when the loop ends for any reason (including ``break`` and Ctrl-C). A device error
(the reader thread failed) raises :class:`~devices.errors.DeviceError`; a disconnect without
reconnection, or the end of a finite source, just ends the iteration.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Callable, Iterator

import numpy as np


from calib_engine.recording import Recording

from .errors import DeviceError
from .samples import Samples
from .stream import ERROR, SampleStream, StreamEvent


def live_batches(
    source: str | SampleStream,
    *,
    until: Callable[[Samples], bool] | None = None,
    duration: float | None = None,
    poll_s: float = 0.1,
    on_event: Callable[[StreamEvent], None] | None = None,
    stream_out: list | None = None,
    **stream_options,
) -> Iterator[Samples]:
    """Yield each new batch (non-empty) from ``source`` until ``until``, ``duration`` or the end.

    ``stream_out``, when a list, receives the SampleStream (to read its stats or metadata).
    """
    own = not isinstance(source, SampleStream)
    stream = SampleStream(source, **stream_options) if own else source
    if stream.state == "idle":
        stream.start()
    if stream_out is not None:
        stream_out.append(stream)
    sub = stream.subscribe("live")
    t0 = time.monotonic()
    try:
        while True:
            for ev in stream.poll_events():
                if on_event:
                    on_event(ev)
            left = None if duration is None else duration - (time.monotonic() - t0)
            if left is not None and left <= 0:
                return
            batch = sub.pull(timeout=poll_s if left is None else min(poll_s, left))
            if len(batch):
                yield batch
                if until is not None and until(batch):
                    return
            elif not stream.running and sub.pending() <= 0:
                if stream.state == ERROR:
                    raise DeviceError(f"reading {stream.url} failed: {stream.error}",
                                      "check the device and the stream format options")
                return
    finally:
        if own:
            stream.stop()
        if on_event:
            for ev in stream.poll_events():
                on_event(ev)


def record_live(
    source: str | SampleStream,
    *,
    until: Callable[[Samples], bool] | None = None,
    duration: float | None = None,
    on_event: Callable[[StreamEvent], None] | None = None,
    **stream_options,
) -> Recording:
    """Collect :func:`live_batches` into a :class:`Recording` (units and lsb_per_g from the stream)."""
    holder: list[SampleStream] = []
    batches = list(live_batches(source, until=until, duration=duration, on_event=on_event,
                                stream_out=holder, **stream_options))
    stream = holder[0]
    allb = Samples.concat(batches)
    units = stream.units or "g"
    temp = allb.temp if allb.has_temp else None
    meta = {k: str(v) for k, v in stream.metadata().items()}
    return Recording(allb.t, allb.acc.reshape(-1, 3), units=units, lsb_per_g=stream.lsb_per_g, temp=temp,
                     metadata=meta, source=stream.url)




def enough_poses(poses, min_poses: int = 12, units: str = "g", lsb_per_g: float | None = None) -> tuple[bool, str]:
    """(True, why) when ``poses`` are enough for the 9-parameter fit: at least ``min_poses``
    rests (imu_tk asks for 12) that pass the same identifiability checks as the solve
    (``calib_engine.pipeline.ready``); else (False, what is still missing)."""
    from calib_engine.pipeline import ready

    return ready(poses, units, lsb_per_g, min_poses=min_poses)


def record_until_calibratable(
    source: str | SampleStream,
    *,
    duration: float | None = None,
    out: str | Path | None = None,
    min_poses: int = 12,
    progress: Callable[[str], None] | None = None,
    on_event: Callable[[StreamEvent], None] | None = None,
    **stream_options,
) -> Recording:
    """Record live until the rests seen are enough to calibrate (:func:`enough_poses`), or for
    ``duration`` s, or until Ctrl-C; return the Recording (written to session ``out`` as it
    arrives when given). Rests are found by ``calib_engine.detection.OnlineDetector`` once
    the first second has measured the sample rate. ``progress`` receives a status line about
    twice a second (default: printed to stderr)."""
    import sys

    from calib_engine.detection import OnlineDetector
    from calib_engine.session_io import SessionWriter

    tty = sys.stderr.isatty()
    own_progress = progress is None
    if progress is None:

        def progress(line: str) -> None:
            # one self-overwriting line on a terminal; whole lines to a log
            first = line.splitlines()[0] if line else ""
            if tty:
                print("\r" + first[:150].ljust(150), end="", file=sys.stderr, flush=True)
            else:
                print(first, file=sys.stderr, flush=True)
    if on_event is None:
        def on_event(ev: StreamEvent) -> None:
            if ev.kind in ("disconnected", "connected", "reconnecting", "error", "warning"):
                print(f"[{ev.kind}] {ev.message}", file=sys.stderr, flush=True)
    holder: list[SampleStream] = []
    batches: list[Samples] = []
    pending: list[Samples] = []
    detector: OnlineDetector | None = None
    poses: list = []
    writer: SessionWriter | None = None
    state = {"done": False, "why": ""}
    next_line = [time.monotonic() + 0.5]

    def until(batch: Samples) -> bool:
        nonlocal detector, writer
        stream = holder[0]
        if out is not None and writer is None:
            meta = {k: v for k, v in stream.metadata().items()}
            cols = ("t", "ax", "ay", "az", "temp") if batch.has_temp else ("t", "ax", "ay", "az")
            writer = SessionWriter(out, meta, cols)
        if writer is not None:
            writer.write(batch.t, batch.acc, batch.temp if "temp" in writer.columns else None)
        if detector is None:
            pending.append(batch)
            got = Samples.concat(pending)
            if len(got) >= 2 and got.t[-1] - got.t[0] >= 1.0:
                rate = (len(got) - 1) / (got.t[-1] - got.t[0])
                detector = OnlineDetector(rate_hz=rate)
                poses.extend(detector.feed(got.t, got.acc))
                pending.clear()
        else:
            poses.extend(detector.feed(batch.t, batch.acc))
        ok, why = enough_poses(poses, min_poses, batch.units, batch.lsb_per_g)
        state["why"] = why
        if time.monotonic() >= next_line[0]:
            st = stream.stats()
            progress(f"{st.summary()}; {detector.state if detector else 'measuring rate'}; {why}")
            next_line[0] = time.monotonic() + 0.5
        state["done"] = ok
        return ok

    try:
        for batch in live_batches(source, until=until, duration=duration, on_event=on_event,
                                  stream_out=holder, **stream_options):
            batches.append(batch)
    except KeyboardInterrupt:
        progress("stopped by Ctrl-C: calibrating with what was recorded")
    finally:
        if writer is not None:
            writer.close()
    if not holder:
        raise DeviceError(f"could not open {source}")
    stream = holder[0]
    progress(("enough rests: " if state["done"] else "recording ended: ") + state["why"])
    if own_progress and tty:
        print(file=sys.stderr)  # end the self-overwriting line
    allb = Samples.concat(batches)
    meta = {k: str(v) for k, v in stream.metadata().items()}
    return Recording(allb.t, allb.acc.reshape(-1, 3), units=stream.units or "g", lsb_per_g=stream.lsb_per_g,
                     temp=allb.temp if allb.has_temp else None, metadata=meta, source=str(out or stream.url))
