"""calib_engine.support.progress.ProgressLine: the one status line of `accelcal record`, live calibration and batches."""

import io

from calib_engine.support.progress import ProgressLine


class Clock:
    def __init__(self) -> None:
        self.now = 100.0

    def __call__(self) -> float:
        return self.now


def test_on_a_terminal_the_line_overwrites_itself_and_clears_longer_text():
    buf = io.StringIO()
    line = ProgressLine(buf, tty=True, width=80, min_interval_s=0.0)
    line.update("recording: 1000 samples")
    line.update("short")
    assert buf.getvalue() == "\rrecording: 1000 samples" + "\rshort" + " " * (len("recording: 1000 samples") - 5)
    assert "\n" not in buf.getvalue()


def test_on_a_terminal_the_line_is_cut_to_the_width_so_it_never_wraps():
    buf = io.StringIO()
    ProgressLine(buf, tty=True, width=10, min_interval_s=0.0).update("x" * 50)
    assert buf.getvalue() == "\r" + "x" * 10


def test_done_ends_the_terminal_line_with_the_final_text():
    buf = io.StringIO()
    line = ProgressLine(buf, tty=True, width=80, min_interval_s=0.0)
    line.update("working")
    line.done("finished")
    assert buf.getvalue().endswith("\rfinished\n")


def test_terminal_updates_faster_than_the_interval_are_skipped_but_done_shows_the_last():
    buf, clock = io.StringIO(), Clock()
    line = ProgressLine(buf, tty=True, width=80, min_interval_s=0.5, clock=clock)
    assert line.update("a")
    clock.now += 0.1
    assert not line.update("b")
    line.done()
    assert buf.getvalue() == "\ra\rb\n"


def test_a_note_breaks_the_terminal_line_and_is_a_whole_line():
    buf = io.StringIO()
    line = ProgressLine(buf, tty=True, width=80, min_interval_s=0.0)
    line.update("status")
    line.note("[disconnected] port closed")
    line.update("status again")
    assert buf.getvalue() == "\rstatus\n[disconnected] port closed\n\rstatus again"


def test_in_a_log_an_unchanged_status_is_written_again_only_every_five_seconds():
    buf, clock = io.StringIO(), Clock()
    line = ProgressLine(buf, tty=False, clock=clock)
    for i in range(10):  # twice a second for 5 s, the same status
        line.update(f"{i * 100} samples; still; 3 rests", key="still; 3 rests")
        clock.now += 0.5
    line.update("1000 samples; still; 3 rests", key="still; 3 rests")
    assert buf.getvalue().splitlines() == ["0 samples; still; 3 rests", "1000 samples; still; 3 rests"]


def test_in_a_log_a_changed_status_is_written_at_once():
    buf, clock = io.StringIO(), Clock()
    line = ProgressLine(buf, tty=False, clock=clock)
    line.update("still; 3 rests")
    clock.now += 0.5
    line.update("moving; 3 rests")
    clock.now += 0.5
    line.update("moving; 3 rests")
    assert buf.getvalue().splitlines() == ["still; 3 rests", "moving; 3 rests"]


def test_in_a_log_only_the_first_line_of_a_status_is_written():
    buf = io.StringIO()
    ProgressLine(buf, tty=False).update("too few rests\n  what to do: turn it")
    assert buf.getvalue() == "too few rests\n"


def test_the_batch_progress_bar_redraws_in_place_on_a_terminal_and_ends_the_line():
    from calib_engine.production.batch import JobResult, Progress

    class Tty(io.StringIO):
        def isatty(self) -> bool:
            return True

    buf = Tty()
    bar = Progress(2, buf)
    bar.update(JobResult(source="a.csv", status="passed", device="a"))
    bar.update(JobResult(source="b.csv", status="failed", device="b"))
    out = buf.getvalue()
    assert out.count("\r") == 2 and out.endswith("\n") and out.count("\n") == 1
    assert "2/2" in out.splitlines()[-1].split("\r")[-1]
