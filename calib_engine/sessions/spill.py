"""A long recording kept on disk instead of in memory: its columns as anonymous float64 files
(in the temporary folder, or ``$ACCELCAL_SPILL_DIR``; never in a RAM file system), read a range
of rows at a time.

Why: calibrating needs the whole recording only for statistics that can be gathered block by
block (the windowed variance, block sums) and for the samples of its rests, read one rest at a
time. Holding 10 h at 1 kHz in memory costs 1.2 GB for the samples alone; spilled, the process
holds a block and a rest. The binary spill (not a second parse of the text) is what makes reading
any rest again cheap and exact: the very float64 values the reader produced, at 24 bytes a row of
three columns, read back with ``os.preadv`` (the page cache holds them, the process does not).
Why not a second parse of the text: it costs 3-7 M rows/s a pass where the spill reads at disk
speed, and every rest would need the byte offset of its first line. Why not ``np.memmap``: the
pages it touches count in the process's resident memory until unmapped.

``SpilledArray`` looks enough like a numpy array for the code that reads rests (``len``,
``shape``, ``x[a:b]``, ``x[i]``, ``x[::k]``, ``x[:, j]``) to run on it unchanged; slicing returns a
fresh in-memory array. ``np.asarray(x)`` reads it whole (short arrays, fallbacks).
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterator

import numpy as np

from calib_engine.sessions.recording import STANDARD_GRAVITY, UNITS, Recording, median_confirmed

# Rows read at a time by the block passes (``SpilledArray.blocks``): 2 MB a column, so the
# temporaries of a pass over hours of samples stay a few tens of MB.
BLOCK_ROWS = 1 << 18


class NeedsMemory(Exception):
    """The streamed path cannot give the in-memory path's exact result for this input (the reason
    is the message); the caller reads or loads the recording whole and goes on as before."""


class Spill:
    """Anonymous column files (``tempfile.TemporaryFile``: no name on disk, so nothing is left
    behind even when the process is killed), closed and freed by ``close`` or at the end of
    ``with``. They are made in ``directory``, else ``spill_folder()``."""

    def __init__(self, directory: str | os.PathLike | None = None) -> None:
        self.directory = directory
        self._files: list = []

    def writer(self, ncols: int) -> "SpillWriter":
        folder = self.directory if self.directory is not None else spill_folder()
        import tempfile  # here: every read imports this module, and few recordings spill

        f = tempfile.TemporaryFile(prefix="accelcal-spill-", dir=folder)
        self._files.append(f)
        return SpillWriter(f, ncols)

    @property
    def open_files(self) -> int:
        """How many of its files are open (written and not freed yet)."""
        return len(self._files)

    def clear(self) -> None:
        """Close and free the files written so far (a read that falls back to memory)."""
        for f in self._files:
            f.close()
        self._files = []

    close = clear

    def __enter__(self) -> "Spill":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


# the file systems whose files are kept in memory: a spill there would cost the RAM it saves
_IN_MEMORY_FS = {"tmpfs", "ramfs"}


def spill_folder() -> str:
    """Where spills go: ``$ACCELCAL_SPILL_DIR``, else the temporary folder unless its file system
    keeps files in memory (a tmpfs /tmp), then ``$XDG_CACHE_HOME/accelcal`` (``~/.cache/accelcal``)."""
    chosen = os.environ.get("ACCELCAL_SPILL_DIR")
    if chosen:
        return chosen
    import tempfile

    tmp = tempfile.gettempdir()
    if _file_system(tmp) not in _IN_MEMORY_FS:
        return tmp
    cache = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "accelcal"
    cache.mkdir(parents=True, exist_ok=True)
    return str(cache)


def _file_system(folder: str) -> str:
    """The type of the file system ``folder`` is on (from /proc/mounts; "" where unknown)."""
    path, best, kind = os.path.realpath(folder), -1, ""
    try:
        with open("/proc/mounts") as f:
            for line in f:
                fields = line.split()
                if len(fields) >= 3:
                    mount = fields[1].replace("\\040", " ")
                    if (path == mount or path.startswith(mount.rstrip("/") + "/")) and len(mount) > best:
                        best, kind = len(mount), fields[2]
    except OSError:
        pass
    return kind


class SpillWriter:
    """Rows of ``ncols`` float64 values appended to one file; ``done()`` gives the SpilledArray."""

    def __init__(self, file, ncols: int) -> None:
        self.file, self.ncols, self.rows = file, int(ncols), 0

    def add(self, rows: np.ndarray) -> None:
        a = np.ascontiguousarray(rows, dtype=np.float64).reshape(-1, self.ncols)
        self.file.write(memoryview(a).cast("B"))
        self.rows += len(a)

    def done(self) -> "SpilledArray":
        self.file.flush()
        return SpilledArray(self.file, self.rows, self.ncols)


class SpilledArray:
    """``n`` rows of ``ncols`` float64 columns in a file; 2-D (n, ncols), or 1-D when it is one
    column (``column`` picks it). ``ops`` are the elementwise steps applied to every value read,
    in order (``("mul", s)``: ``t *= s``; ``("div", r)``: ``t /= r``), so ``t * scale`` and
    ``index / rate`` cost no copy of the file and give the values the in-memory reader computes."""

    def __init__(self, file, n: int, ncols: int, column: int | None = None,
                 ops: tuple[tuple[str, float], ...] = ()) -> None:
        self.file = file  # an open binary file; None: the values are the row numbers
        self.n, self.ncols, self.column, self.ops = int(n), int(ncols), column, tuple(ops)

    # --- what numpy code reads
    def __len__(self) -> int:
        return self.n

    @property
    def ndim(self) -> int:
        return 1 if self.column is not None else 2

    @property
    def shape(self) -> tuple[int, ...]:
        return (self.n,) if self.column is not None else (self.n, self.ncols)

    dtype = np.dtype(np.float64)

    def __getitem__(self, key):
        if isinstance(key, tuple):
            rows, col = key
            if self.column is None and isinstance(rows, slice) and rows == slice(None) and isinstance(col, (int, np.integer)):
                return self._derived(column=int(col))
            raise TypeError(f"SpilledArray supports x[:, j] only, got {key!r}")
        if isinstance(key, (int, np.integer)):
            i = int(key) + (self.n if key < 0 else 0)
            if not 0 <= i < self.n:
                raise IndexError(f"index {int(key)} out of range for {self.n} rows")
            return self.read(i, i + 1)[0]
        if isinstance(key, slice):
            a, b, step = key.indices(self.n)
            if step == 1:
                return self.read(a, max(a, b))
            if step > 1:
                return self._strided(a, b, step)
        raise TypeError(f"SpilledArray supports integers and slices, got {key!r}")

    def __array__(self, dtype=None, copy=None):
        out = self.read(0, self.n)
        return out if dtype is None else out.astype(dtype, copy=False)

    def copy(self) -> "SpilledArray":
        return self  # its values never change in place

    def __imul__(self, scale):
        return self._derived(ops=self.ops + (("mul", float(scale)),))

    def __itruediv__(self, divisor):
        return self._derived(ops=self.ops + (("div", float(divisor)),))

    def __truediv__(self, divisor):
        return self._derived(ops=self.ops + (("div", float(divisor)),))

    def sum(self) -> float:
        """The sum of every value, block by block (the reader asks only whether it is finite)."""
        with np.errstate(over="ignore", invalid="ignore"):
            return float(sum(float(b.sum()) for b in self.blocks()))

    # --- reading
    def _derived(self, **kw) -> "SpilledArray":
        args = dict(file=self.file, n=self.n, ncols=self.ncols, column=self.column, ops=self.ops)
        args.update(kw)
        return SpilledArray(**args)

    def _raw(self, a: int, b: int) -> np.ndarray:
        if self.file is None:
            return np.arange(a, b, dtype=float).reshape(-1, 1)
        out = np.empty((b - a, self.ncols))
        if b > a:
            want = out.nbytes
            got = os.preadv(self.file.fileno(), [memoryview(out).cast("B")], a * self.ncols * 8)
            if got != want:
                raise OSError(f"spill file: short read ({got} of {want} bytes)")
        return out

    def read(self, a: int, b: int) -> np.ndarray:
        """Rows [a, b) as a fresh array ((m,) for one column, else (m, ncols))."""
        a, b = max(int(a), 0), min(int(b), self.n)
        b = max(a, b)
        raw = self._raw(a, b)
        out = raw[:, self.column].copy() if self.column is not None and self.ncols > 1 else (
            raw[:, 0] if self.column is not None else raw)
        for op, v in self.ops:
            if op == "mul":
                out *= v
            else:
                out /= v
        return out

    def _strided(self, a: int, b: int, step: int) -> np.ndarray:
        idx = np.arange(a, b, step)
        # row by row only where that reads less: a one-row read costs about 10 us, a block read
        # about 8 ns a row (so a[::63] read in blocks took 0.05 s, a[::64] row by row 0.56 s)
        if step >= 1300:
            return np.array([self.read(int(i), int(i) + 1)[0] for i in idx]).reshape((len(idx),) + self.shape[1:])
        parts = []
        for lo in range(a, b, BLOCK_ROWS - BLOCK_ROWS % step):
            hi = min(lo + BLOCK_ROWS - BLOCK_ROWS % step, b)
            parts.append(self.read(lo, hi)[::step])
        return np.concatenate(parts) if parts else self.read(0, 0)[: len(idx)]

    def blocks(self, rows: int = BLOCK_ROWS, start: int = 0) -> Iterator[np.ndarray]:
        """Consecutive blocks of ``rows`` rows from ``start`` (the last one shorter)."""
        for a in range(start, self.n, rows):
            yield self.read(a, a + rows)

    def truncated(self, n: int) -> "SpilledArray":
        """The first ``n`` rows (a reader dropping an unterminated last line)."""
        out = self._derived()
        out.n = min(int(n), self.n)
        return out


def row_times(n: int, rate: float) -> SpilledArray:
    """t = row number / rate (a file without a time column), computed on read as the reader does
    (``np.arange(n, dtype=float)`` then ``/= rate``): no file at all."""
    return SpilledArray(None, n, 1, 0, (("div", float(rate)),))


def is_spilled(x) -> bool:
    return isinstance(x, SpilledArray)


@dataclass
class StreamedRecording:
    """A Recording whose samples stay in a Spill (``t``, ``acc``, ``temp``, ``gyro`` are
    SpilledArrays or None); the same fields and the same ``rate_hz`` and ``nominal_g`` as
    ``Recording``. ``load()`` gives the in-memory Recording (the fallback for what the streamed
    path does not cover)."""

    t: SpilledArray
    acc: SpilledArray
    units: str = "g"
    lsb_per_g: float | None = None
    gravity: float = STANDARD_GRAVITY
    temp: SpilledArray | None = None
    columns: dict = field(default_factory=dict)
    gyro: SpilledArray | None = None
    metadata: dict[str, str] = field(default_factory=dict)
    source: str | None = None
    sha256: str | None = None
    spill: Spill | None = None

    def __post_init__(self) -> None:
        if self.units not in UNITS:
            raise ValueError(f"units must be one of {UNITS}, got {self.units!r}")
        if len(self.t) != len(self.acc):
            raise ValueError(f"t has {len(self.t)} rows but acc has {len(self.acc)}")
        self._rate: float | None = None

    def __len__(self) -> int:
        return len(self.t)

    @property
    def rate_hz(self) -> float:
        """Median sample rate, as ``Recording.rate_hz``: its exact value (irregular steps are
        resolved by ``streamed_median_step``'s exact passes)."""
        if self._rate is None:
            if len(self.t) < 2:
                self._rate = 0.0
            else:
                dt = streamed_median_step(self.t)
                self._rate = float(1.0 / dt) if dt > 0 else 0.0
        return self._rate

    def nominal_g(self) -> float:
        return Recording.nominal_g(self)  # type: ignore[arg-type]

    def load(self) -> Recording:
        """The whole recording in memory (what the streamed path falls back to)."""
        arr = lambda a: None if a is None else np.asarray(a)  # noqa: E731
        return Recording(t=arr(self.t), acc=arr(self.acc), units=self.units, lsb_per_g=self.lsb_per_g,
                         gravity=self.gravity, temp=arr(self.temp), columns=dict(self.columns), gyro=arr(self.gyro),
                         metadata=dict(self.metadata), source=self.source, sha256=self.sha256)

    def close(self) -> None:
        if self.spill is not None:
            self.spill.close()

    def __enter__(self) -> "StreamedRecording":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def spill_recording(rec: Recording, spill: Spill, rows: int = BLOCK_ROWS) -> StreamedRecording:
    """An in-memory Recording copied into ``spill`` (tests, and recordings made in memory)."""
    def put(a: np.ndarray | None) -> SpilledArray | None:
        if a is None:
            return None
        a = np.asarray(a, float)
        w = spill.writer(1 if a.ndim == 1 else a.shape[1])
        for i in range(0, len(a), rows):
            w.add(a[i : i + rows])
        out = w.done()
        return out[:, 0] if a.ndim == 1 else out

    return StreamedRecording(t=put(rec.t), acc=put(rec.acc), units=rec.units, lsb_per_g=rec.lsb_per_g,
                             gravity=rec.gravity, temp=put(rec.temp), columns={}, gyro=put(rec.gyro),
                             metadata=dict(rec.metadata), source=rec.source, sha256=rec.sha256, spill=spill)


# the strided sample median_exact guesses from: every (n // _GUESS) th step
_GUESS = 4096


def streamed_median_step(t: SpilledArray, rows: int = BLOCK_ROWS, collect: int | None = None) -> float:
    """``median_exact(np.diff(t))`` of a spilled time column, block by block: the strided guess,
    confirmed by the counts below, equal to and above it; when they do not confirm it (a clock
    with jitter), the middle steps found exactly by ``_kth_steps`` and np.median taken of them.
    ``rows`` and ``collect`` (values gathered at most, default _COLLECT) tune the passes only."""
    n = len(t) - 1
    stride = max(n // _GUESS, 1)
    starts = np.arange(0, n, stride)
    sample = np.array([t[int(i) + 1] - t[int(i)] for i in starts]) if stride > 1 else np.diff(t.read(0, n + 1))
    guess = float(np.median(sample))
    below = equal = above = 0
    for d in _steps(t, rows):
        below += int(np.count_nonzero(d < guess))
        equal += int(np.count_nonzero(d == guess))
        above += int(np.count_nonzero(d > guess))
    if median_confirmed(below, equal, above, n):
        return guess
    if below + equal + above != n:  # a NaN step: np.median says NaN
        return float("nan")
    return float(np.median(_kth_steps(t, (n - 1) // 2, 2 - n % 2, rows, collect or _COLLECT)))


def _steps(t: SpilledArray, rows: int) -> Iterator[np.ndarray]:
    """np.diff(t) block by block (each block's first step is from the block before)."""
    prev = None
    for block in t.blocks(rows):
        yield np.diff(block) if prev is None else np.diff(np.concatenate([[prev], block]))
        prev = block[-1]


# a radix selection's bins: 16 bits of the sortable key a pass
_RADIX = 16


_COLLECT = 1 << 20  # values gathered and sorted once the bin holding the rank has at most this many


def _keys(d: np.ndarray) -> np.ndarray:
    """uint64 keys that sort as the float64 values do (finite values; -0.0 just below 0.0)."""
    b = np.ascontiguousarray(d, dtype=np.float64).view(np.uint64)
    return np.where(b >> np.uint64(63), ~b, b | np.uint64(1 << 63))


def _kth_steps(t: SpilledArray, k: int, count: int, rows: int, collect: int) -> np.ndarray:
    """The ``count`` (1 or 2) steps of t at sorted ranks k, k + 1 (0-based), exactly: a radix
    selection on the steps' sortable keys, 16 bits a pass over the column, until the bin holding
    rank k holds few enough values to be gathered and sorted; a second rank beyond that bin is
    the smallest step above it (one more pass). Memory: a histogram and at most ``collect`` values."""
    prefix, shift, below = 0, 64, 0  # the keys whose top (64 - shift) bits are prefix; `below` lie under them
    while True:
        shift -= _RADIX
        hist = np.zeros(1 << _RADIX, dtype=np.int64)
        for d in _steps(t, rows):
            key = _keys(d)
            if shift + _RADIX < 64:
                key = key[(key >> np.uint64(shift + _RADIX)) == np.uint64(prefix)]
            hist += np.bincount(((key >> np.uint64(shift)) & np.uint64((1 << _RADIX) - 1)).astype(np.intp),
                                minlength=1 << _RADIX)
        cum = np.cumsum(hist)
        j = int(np.searchsorted(cum, k - below, side="right"))
        below += int(cum[j - 1]) if j else 0
        prefix = (prefix << _RADIX) | j
        if hist[j] <= collect or shift == 0:
            break
    top = np.uint64(prefix)
    got = np.sort(np.concatenate([d[(_keys(d) >> np.uint64(shift)) == top] for d in _steps(t, rows)]))
    out = list(got[k - below : k - below + count])
    if len(out) < count:  # the next rank lies above this bin: the smallest step there
        out.append(min(float(d[(_keys(d) >> np.uint64(shift)) > top].min(initial=np.inf)) for d in _steps(t, rows)))
    return np.array(out[:count], dtype=float)
