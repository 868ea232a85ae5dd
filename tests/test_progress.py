"""The progress bar (fogpr_jax/progress.py) with a fake clock."""

import io

from fogpr_jax.progress import Progress, format_duration


class Clock:
    def __init__(self):
        self.t = 100.0

    def __call__(self):
        return self.t


def test_eta_is_remaining_work_over_this_sessions_rate():
    clock, out = Clock(), io.StringIO()
    bar = Progress(100, initial=40, stream=out, clock=clock, min_interval=0)
    assert bar.eta() is None
    clock.t += 10.0
    bar.update(20)  # 20 fresh items in 10 s -> 2/s; 40 left -> 20 s
    assert bar.eta() == 20.0 and bar.rate() == 2.0
    line = out.getvalue().strip().splitlines()[-1]
    assert "60/100" in line and "60%" in line and "ETA 0:00:20" in line and "2/s" in line
    clock.t += 20.0
    bar.update(40)
    assert bar.eta() == 0.0 and "100/100" in out.getvalue().splitlines()[-1]


def test_redraws_are_rate_limited_but_the_last_one_always_draws():
    clock, out = Clock(), io.StringIO()
    bar = Progress(10, stream=out, clock=clock, min_interval=5.0)
    for _ in range(9):
        clock.t += 0.1
        bar.update(1)
    assert len(out.getvalue().splitlines()) == 1
    bar.update(1)
    assert len(out.getvalue().splitlines()) == 2


def test_format_duration():
    assert format_duration(3725.2) == "1:02:05"
    assert format_duration(None) == "?" and format_duration(float("inf")) == "?"
