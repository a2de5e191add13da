"""Batch calibration: many recordings (or live devices) in parallel processes, one result each.

``expand_inputs`` turns files, folders and glob patterns into a list of recordings (an input that
matches nothing stays in the list, so its row says so instead of vanishing). ``run_batch`` runs one
``BatchJob`` per recording in a ``ProcessPoolExecutor`` (2 workers by default): each job reads the
recording (``session_io.read_session``, or a given reader such as a live-device recorder), calls
``pipeline.calibrate_recording`` and renders its files (calibration JSON, C header, HTML report,
any extra export). The parent writes each result folder atomically as soon as its job finishes,
so an interrupted batch keeps everything finished so far, then writes ``summary.csv`` and
``summary.html``. A job that fails becomes a row with the CalibrationError's reason and advice
(or the reader's message naming the file and line); a worker process that dies (a crash, the
OOM killer) breaks the pool, so its unfinished jobs are rerun one per fresh process and only the
one that kills its process again is reported as such. Nothing stops the other jobs.

Exit status (``BatchSummary.exit_code``): 0 every recording passed; 3 all calibrated but some
failed a quality gate; 1 some could not be calibrated; 2 nothing to do.
"""

from __future__ import annotations

import csv
import glob
import io
import os
import sys
import time
from concurrent.futures import Future, ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, TextIO

from ..atomic import write_text_atomic
from ..errors import EXIT_FAILED, EXIT_GATE, EXIT_OK, EXIT_USAGE, CalibrationError
from ..progress import ProgressLine
from .report import SummaryRow, failure_report, summary_page

RECORDING_SUFFIXES = (".csv", ".txt", ".tsv", ".dat", ".mat", ".log")
SUMMARY_COLUMNS = ("device", "source", "status", "poses", "rms_residual", "units", "failed_gates", "reason", "advice",
                   "folder", "seconds")


def expand_inputs(inputs: list[str], suffixes: tuple[str, ...] = RECORDING_SUFFIXES) -> list[str]:
    """Files as given, folders searched recursively for recording files, globs expanded (sorted).

    Device URLs (``scheme://...``) pass through. An input matching nothing is kept as it is, so
    the batch reports it ("no such file") rather than losing it. Duplicates are removed.
    """
    out: list[str] = []
    for item in inputs:
        if "://" in item:
            out.append(item)
        elif os.path.isdir(item):
            found = sorted(str(p) for p in Path(item).rglob("*") if p.is_file() and p.suffix.lower() in suffixes)
            out.extend(found or [item])
        elif any(c in item for c in "*?["):
            out.extend(sorted(glob.glob(item, recursive=True)) or [item])
        else:
            out.append(item)
    seen: set[str] = set()
    return [x for x in out if not (x in seen or seen.add(x))]


@dataclass
class BatchJob:
    """One recording to calibrate. ``reader(source, **read_options) -> Recording`` defaults to
    ``session_io.read_session``; it must be a module-level function (it is sent to a process)."""

    source: str
    options: object = None  # pipeline.CalibrateOptions; None: its defaults
    read_options: dict = field(default_factory=dict)
    exports: tuple[str, ...] = ()  # formats written besides calibration.json, the header and the report
    device: str | None = None
    reader: Callable | None = None


@dataclass
class JobResult:
    source: str
    status: str  # passed | gate_failed | failed
    device: str
    files: dict[str, str] = field(default_factory=dict)  # file name -> text, written into the device folder
    reason: str = ""
    advice: str = ""
    details: dict = field(default_factory=dict)
    poses: int | None = None
    rms_residual: float | None = None
    units: str = ""
    failed_gates: str = ""
    warnings: list[str] = field(default_factory=list)
    seconds: float = 0.0
    calibration: dict | None = None


def _device_guess(source: str) -> str:
    return Path(source.split("?")[0]).stem or source


def run_job(job: BatchJob) -> JobResult:
    """Read, calibrate and render one recording. Never raises: every failure becomes a result."""
    t0 = time.perf_counter()
    try:
        return _run_job(job, t0)
    except CalibrationError as e:
        dev = job.device or _device_guess(job.source)
        details = {k: v for k, v in (e.details or {}).items() if isinstance(v, (int, float, str))}
        return JobResult(job.source, "failed", dev, {"report.html": failure_report(dev, job.source, e.reason, e.advice, details)},
                         reason=e.reason, advice=e.advice, details=details, seconds=time.perf_counter() - t0)
    except Exception as e:  # unreadable file, bad option, a bug: the row says which
        dev = job.device or _device_guess(job.source)
        kind = "" if isinstance(e, (OSError, ValueError)) else f"{type(e).__name__}: "
        reason = f"{kind}{e}"
        return JobResult(job.source, "failed", dev, {"report.html": failure_report(dev, job.source, reason)},
                         reason=reason, seconds=time.perf_counter() - t0)


def _run_job(job: BatchJob, t0: float) -> JobResult:
    from ..exporters import render
    from ..exporters.identity import c_identifier, device_id, with_provenance
    from ..pipeline import CalibrateOptions, calibrate_recording
    from .report import device_report

    if job.reader is None and "://" not in job.source and not os.path.exists(job.source):
        raise FileNotFoundError(f"{job.source}: no such file or directory")
    if job.reader is None:
        from ..session_io import read_session

        reader = read_session
    else:
        reader = job.reader
    rec = reader(job.source, **job.read_options)
    cal = calibrate_recording(rec, job.options or CalibrateOptions())
    with_provenance(cal, device=job.device, session=None, sha256=rec.sha256)
    if not cal.source.get("file"):
        cal.source["file"] = job.source
    dev = device_id(cal)
    warnings: list[str] = []
    files = {"calibration.json": cal.to_json()}
    header, w = render(cal, "header")
    files[f"{c_identifier(dev)}.h"] = header
    warnings += w
    for fmt in job.exports:
        from ..exporters import get_format

        text, w = render(cal, fmt)
        files[f"calibration{get_format(fmt).suffix}" if fmt != "json" else "calibration.json"] = text
        warnings += [f"{fmt}: {x}" for x in w]
    files["report.html"] = device_report(cal)
    q = cal.quality or {}
    failed = [c for c in q.get("checks", []) if isinstance(c, dict) and not c.get("pass", True)]
    return JobResult(
        source=job.source, status="passed" if cal.passed else "gate_failed", device=dev, files=files,
        reason="; ".join(c.get("reason", "") for c in failed if c.get("reason")),
        advice="; ".join(c.get("advice", "") for c in failed if c.get("advice")),
        poses=q.get("poses"), rms_residual=q.get("rms_residual"), units=cal.output_units,
        failed_gates=", ".join(str(c.get("name")) for c in failed), warnings=warnings,
        seconds=time.perf_counter() - t0, calibration=cal.to_dict(),
    )


class Progress:
    """A progress bar on a stream (stderr): redrawn in place on a terminal, a line per job otherwise."""

    def __init__(self, total: int, stream: TextIO | None = None, width: int = 28):
        self.total, self.width = total, width
        self.stream = stream if stream is not None else sys.stderr
        # every job's line differs, so a log still gets one per job
        self.line = ProgressLine(self.stream, min_interval_s=0.0)
        self.tty = self.line.tty
        self.done = 0
        self.counts = {"passed": 0, "gate_failed": 0, "failed": 0}
        self.t0 = time.perf_counter()

    def update(self, result: JobResult) -> None:
        self.done += 1
        self.counts[result.status] = self.counts.get(result.status, 0) + 1
        frac = self.done / max(self.total, 1)
        bar = "#" * int(round(frac * self.width))
        elapsed = time.perf_counter() - self.t0
        eta = elapsed / self.done * (self.total - self.done)
        c = self.counts
        line = (f"[{bar:<{self.width}}] {self.done}/{self.total}  passed {c['passed']}  gate {c['gate_failed']}  "
                f"failed {c['failed']}  eta {eta:.0f} s  {result.status}: {Path(result.source).name}")
        if self.done >= self.total:
            self.line.done(line)
        else:
            self.line.update(line)


@dataclass
class BatchSummary:
    rows: list[SummaryRow]
    out_dir: Path
    seconds: float
    results: list[JobResult] = field(default_factory=list)

    @property
    def exit_code(self) -> int:
        if not self.rows:
            return EXIT_USAGE
        if any(r.status == "failed" for r in self.rows):
            return EXIT_FAILED
        if any(r.status == "gate_failed" for r in self.rows):
            return EXIT_GATE
        return EXIT_OK

    def table(self, max_reason: int = 70) -> str:
        """The summary as an aligned text table (what the CLI prints)."""
        label = {"passed": "passed", "gate_failed": "GATE FAILED", "failed": "FAILED"}
        head = ("folder", "result", "poses", "rms", "why")
        body = []
        for r in self.rows:
            why = " ".join(x for x in (r.failed_gates and f"[{r.failed_gates}]", r.reason) if x)
            rms = "" if r.rms_residual is None else f"{r.rms_residual:.3g} {r.units}"
            body.append((r.folder or r.device, label.get(r.status, r.status), "" if r.poses is None else str(r.poses), rms,
                         why if len(why) <= max_reason else why[: max_reason - 3] + "..."))
        widths = [max(len(x[i]) for x in [head, *body]) for i in range(4)]
        lines = ["  ".join(h.ljust(w) for h, w in zip(head[:4], widths)) + "  why"]
        lines += ["  ".join(c.ljust(w) for c, w in zip(row[:4], widths)) + "  " + row[4] for row in body]
        n = {k: sum(r.status == k for r in self.rows) for k in label}
        lines.append(f"{len(self.rows)} recordings in {self.seconds:.1f} s: {n['passed']} passed, "
                     f"{n['gate_failed']} failed a quality gate, {n['failed']} could not be calibrated")
        return "\n".join(lines)


def summary_csv(rows: list[SummaryRow]) -> str:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(SUMMARY_COLUMNS)
    for r in rows:
        w.writerow([r.device, r.source, r.status, "" if r.poses is None else r.poses,
                    "" if r.rms_residual is None else repr(float(r.rms_residual)), r.units, r.failed_gates, r.reason,
                    r.advice, r.folder, f"{r.seconds:.3f}" if r.seconds is not None else ""])
    return buf.getvalue()


def _unique_folder(device: str, source: str, used: set[str]) -> str:
    from ..exporters.identity import file_slug

    name = file_slug(device)
    if name in used:  # another recording of the same id: tell them apart by where they came from
        src = Path(source.split("?")[0])
        tag = src.parent.name or src.stem
        name = f"{name}-{file_slug(tag)}"
    base, k = name, 2
    while name in used:
        name, k = f"{base}-{k}", k + 1
    used.add(name)
    return name


def _write_result(res: JobResult, out_dir: Path, used: set[str], history) -> SummaryRow:
    folder = _unique_folder(res.device, res.source, used)
    for name, text in res.files.items():
        write_text_atomic(out_dir / folder / name, text)
    if history is not None and res.calibration is not None:
        from ..calibration import Calibration

        history.add(Calibration.from_dict(res.calibration))
    return SummaryRow(source=res.source, device=res.device, status=res.status, reason=res.reason, advice=res.advice,
                      poses=res.poses, rms_residual=res.rms_residual, units=res.units, folder=folder,
                      seconds=res.seconds, failed_gates=res.failed_gates)


def _isolated(job: BatchJob) -> JobResult:
    """Rerun one job in a fresh process of its own (after a worker died)."""
    with ProcessPoolExecutor(max_workers=1) as pool:
        try:
            return pool.submit(run_job, job).result()
        except BrokenProcessPool:
            dev = job.device or _device_guess(job.source)
            reason = "the worker process calibrating this recording died (crash or out of memory)"
            return JobResult(job.source, "failed", dev, {"report.html": failure_report(dev, job.source, reason)}, reason=reason)


def run_batch(
    jobs: list[BatchJob],
    out_dir: str | os.PathLike,
    workers: int = 2,
    progress: Progress | None = None,
    history=None,
) -> BatchSummary:
    """Run every job (``workers`` processes), write the result folders and the summary files."""
    t0 = time.perf_counter()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    used: set[str] = set()
    rows_by_index: dict[int, SummaryRow] = {}
    results: dict[int, JobResult] = {}
    crashed: list[int] = []

    def finish(i: int, res: JobResult) -> None:
        results[i] = res
        rows_by_index[i] = _write_result(res, out, used, history)
        if progress is not None:
            progress.update(res)

    if jobs:
        with ProcessPoolExecutor(max_workers=max(1, min(workers, len(jobs)))) as pool:
            futures: dict[Future, int] = {pool.submit(run_job, job): i for i, job in enumerate(jobs)}
            pending = set(futures)
            from concurrent.futures import FIRST_COMPLETED, wait

            while pending:
                done, pending = wait(pending, return_when=FIRST_COMPLETED)
                for f in done:
                    i = futures[f]
                    try:
                        finish(i, f.result())
                    except BrokenProcessPool:
                        crashed.append(i)
        for i in sorted(crashed):
            finish(i, _isolated(jobs[i]))
    rows = [rows_by_index[i] for i in range(len(jobs))]
    summary = BatchSummary(rows, out, time.perf_counter() - t0, [results[i] for i in range(len(jobs))])
    write_text_atomic(out / "summary.csv", summary_csv(rows))
    write_text_atomic(out / "summary.html", summary_page(rows))
    return summary
