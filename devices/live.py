"""The live hook for ``accelcal calibrate URL``: open a device and hand out sample batches until
a stop condition, so the caller (the lead's ``app.cli.calibrate``) can detect rests as it goes.

::

    from devices.live import live_batches, record_until_calibratable

    for batch in live_batches("sim://?rate=200", duration=120, until=my_stop_rule):
        detector.feed(batch.t, batch.acc)          # Samples: t, acc (n,3), temp, units, lsb_per_g

    rec = record_until_calibratable("serial:///dev/ttyACM0", duration=600, out="s.csv")  # -> Recording

``until(batch) -> bool`` is called after each batch is yielded; True stops. The stream is
closed when the loop ends for any reason (including ``break`` and Ctrl-C). A device error
(the reader thread failed) raises :class:`~devices.errors.DeviceError`; a disconnect without
reconnection, or the end of a finite source, just ends the iteration.

``record_until_calibratable`` feeds each batch to ``calib_engine.live_rests.LiveRests`` (the one
live loop: rate probe, online detector, enough, next pose) and stops on its ``enough()``, which is
``calib_engine.pipeline.ready``: the same rest count, units, gravity, nominal offset and
identifiability checks as the solve that follows, so "enough" means the solve will accept it.
Its status line says which orientation to hold next (``LiveRests.next_pose``).
"""

from __future__ import annotations

import sys
import time
from pathlib import Path
from typing import Callable, Iterator

import numpy as np

from calib_engine.live_rests import LiveRests
from calib_engine.sessions.recording import Recording

from devices.errors import DeviceError
from devices.samples import Samples
from devices.stream import ERROR, SampleStream, StreamEvent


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


JUDGE_EVERY_S = 0.2  # board seconds fed to the rest detector between two judgements of "enough"


def _piece_ends(t: np.ndarray, span_s: float) -> list[int]:
    """Where to cut a batch with times ``t`` into consecutive pieces of at most ``span_s`` of board
    time (the last end is ``len(t)``)."""
    if len(t) == 0:
        return []
    cuts = np.unique(np.searchsorted(t, np.arange(t[0] + span_s, t[-1], span_s), "right"))
    return [*(int(i) for i in cuts if 0 < i < len(t)), len(t)]


def record_until_calibratable(
    source: str | SampleStream,
    *,
    duration: float | None = None,
    out: str | Path | None = None,
    overwrite: bool = False,
    min_poses: int = 12,
    nominal_offset=None,
    gravity: float | None = None,
    detector=None,
    progress: Callable[[str], None] | None = None,
    on_event: Callable[[StreamEvent], None] | None = None,
    noise_profile=None,
    learn_noise: bool = False,
    live_out: list | None = None,
    reach_deg: float | str | None = None,
    prior: bool = False,
    **stream_options,
) -> Recording:
    """Record live until the rests seen are enough to calibrate (``LiveRests.enough``, the engine's ``enough_rests``, with
    ``min_poses``, ``nominal_offset`` and ``gravity``: pass the solve's), or for ``duration`` s,
    or until Ctrl-C; return the Recording (written to session ``out`` as it arrives when given).

    ``out`` is checked before the device is opened: FileExistsError naming it when it exists
    and not ``overwrite``. Rests are found by ``calib_engine.live_rests.LiveRests`` (the online
    detector with ``detector``, a ``DetectorConfig``; None: its defaults, built once the first
    second has measured the sample rate), as the window and ``verify`` find them. ``progress`` receives a status line about twice a second ending with the
    orientation to hold next (default: one ``calib_engine.support.progress.ProgressLine`` on stderr:
    in place on a terminal; in a log, a line when the status changes or every 5 s).
    ``noise_profile``, ``learn_noise``: the part's noise for the detector (``LiveRests``);
    ``live_out``, when a list, receives the ``LiveRests`` (its measured noise, its rests).
    ``reach_deg`` (degrees, or "learn": the largest tilt seen so far) is a mounted board's reach
    around its first rest: the guidance keeps to it and "enough" judges that reachable set;
    ``prior`` says the solve will have a prior (``pipeline.ready_within_reach``).
    """
    from calib_engine.support.progress import ProgressLine
    from calib_engine.sessions.writer import SessionWriter

    from devices.recorder import check_out, open_session_writer, write_batch

    if out is not None:
        check_out(out, overwrite)
    line: ProgressLine | None = None
    if progress is None:
        line = ProgressLine()
        status_key: list[str] = [""]

        def progress(text: str) -> None:
            line.update(text, key=status_key[0])
    if on_event is None:
        def on_event(ev: StreamEvent) -> None:
            if ev.kind in ("disconnected", "connected", "reconnecting", "error", "warning"):
                msg = f"[{ev.kind}] {ev.message}"
                if line is not None:
                    line.note(msg)
                else:
                    print(msg, file=sys.stderr, flush=True)
    holder: list[SampleStream] = []
    batches: list[Samples] = []
    live: LiveRests | None = None
    writer: SessionWriter | None = None
    state = {"done": False, "why": "", "next": ""}
    next_line = [time.monotonic() + 0.5]

    def until(batch: Samples) -> bool:
        nonlocal live, writer
        stream = holder[0]
        if out is not None and writer is None:
            writer = open_session_writer(out, stream, batch, overwrite=overwrite)
        if live is None:  # the stream's units are known from its first batch
            live = LiveRests(detector, units=batch.units, lsb_per_g=batch.lsb_per_g,
                             nominal_offset=nominal_offset, gravity=gravity, min_poses=min_poses,
                             noise_profile=noise_profile, learn_noise=learn_noise,
                             reach_deg=reach_deg, prior=prior)
            if live_out is not None:
                live_out.append(live)
        # "enough" is judged every JUDGE_EVERY_S of board time, not once a batch: a batch's length
        # follows the machine's scheduling (at speed=max, or on a loaded machine, it can hold
        # several rests), and the recording then ends at most that long after the deciding rest
        start = 0
        for end in _piece_ends(batch.t, JUDGE_EVERY_S):
            # rests keep their temperature (thermal terms); judged once per rest count by LiveRests
            live.feed(batch.t[start:end], batch.acc[start:end], batch.temp[start:end])
            state["done"], state["why"] = live.enough()
            start = end
            if state["done"]:
                break
        if start < len(batch):
            batch = Samples(batch.t[:start], batch.acc[:start], batch.temp[:start], batch.units, batch.lsb_per_g)
        batches.append(batch)
        if writer is not None:
            write_batch(writer, batch)
        state["next"] = live.next_pose()
        if time.monotonic() >= next_line[0]:
            st = stream.stats()
            # the next pose before the (long) reason, so a narrow terminal still shows it
            status = f"{live.state}; {live.rests} rests"
            if state["next"]:
                status += f"; next: {state['next']}"
            status += f"; {state['why'].splitlines()[0] if state['why'] else ''}"
            if line is not None:
                status_key[0] = status
            progress(f"{st.summary()}; {status}")
            next_line[0] = time.monotonic() + 0.5
        return state["done"]

    try:
        for _batch in live_batches(source, until=until, duration=duration, on_event=on_event,
                                   stream_out=holder, **stream_options):
            pass  # until() keeps (and writes) each batch, cut where the rests became enough
    except KeyboardInterrupt:
        if line is not None:
            line.note("stopped by Ctrl-C: calibrating with what was recorded")
        else:
            progress("stopped by Ctrl-C: calibrating with what was recorded")
    finally:
        if writer is not None:
            writer.close()
    if not holder:
        raise DeviceError(f"could not open {source}")
    stream = holder[0]
    final = ("enough rests: " if state["done"] else "recording ended: ") + state["why"]
    if line is not None:
        line.done(final)
    else:
        progress(final)
    allb = Samples.concat(batches)
    meta = {k: str(v) for k, v in stream.metadata().items()}
    return Recording(allb.t, allb.acc.reshape(-1, 3), units=stream.units or "g", lsb_per_g=stream.lsb_per_g,
                     temp=allb.temp if allb.has_temp else None, metadata=meta, source=str(out or stream.url))
