"""The progress of a batch counts steps per run and runs, says when kernels load, and estimates the
time left from the stepping alone (not from the compile before the first launch returned)."""
import io

from warp_filament.progress import step_printer


class Clock:
    def __init__(self):
        self.t = 0.0

    def __call__(self):
        return self.t


def test_counts_in_their_units_and_time_left_from_stepping_alone():
    out, clock, runs = io.StringIO(), Clock(), 4
    show = step_printer(runs, out, clock, every=0.0)
    assert "loading kernels" in out.getvalue()
    clock.t = 60.0                                       # a cold cache: 60 s of compile, one launch
    show(250 * runs, 1000 * runs)
    clock.t = 61.0                                       # 250 steps per second of stepping
    show(500 * runs, 1000 * runs)
    lines = out.getvalue().splitlines()
    assert lines[1] == "  kernels ready after 60.0 s"
    assert "step 250/1000 of each of 4 runs" in lines[2] and "after the next launch" in lines[2]
    assert "step 500/1000 of each of 4 runs" in lines[3] and "~    2.0 s left" in lines[3]
    assert "1.0 s stepping" in lines[3]


def test_a_log_gets_a_line_per_tenth_and_the_last():
    out, clock = io.StringIO(), Clock()
    show = step_printer(2, out, clock)
    for k in range(1, 101):
        clock.t = float(k)
        show(2 * k, 200)
    steps = [ln for ln in out.getvalue().splitlines() if "step " in ln]
    assert 10 <= len(steps) <= 12 and "step 100/100 of each of 2 runs" in steps[-1]
