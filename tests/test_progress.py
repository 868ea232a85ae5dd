"""The progress bar (fogpr_jax/progress.py, tqdm underneath) with a fake clock."""

import io

from fogpr_jax.progress import Progress


class Clock:
    def __init__(self):
        self.t = 100.0

    def __call__(self):
        return self.t


def drawn(out: io.StringIO) -> list[str]:
    """The lines a text bar drew (tqdm redraws in place with a carriage return)."""
    return [s for s in out.getvalue().replace("\r", "\n").splitlines() if s.strip()]


def test_eta_is_remaining_work_over_this_runs_rate():
    clock, out = Clock(), io.StringIO()
    bar = Progress(100, initial=40, stream=out, clock=clock, min_interval=0)
    assert bar.eta() is None
    clock.t += 10.0
    bar.update(20)  # 20 fresh items in 10 s -> 2/s; 40 left -> 20 s
    assert bar.eta() == 20.0 and bar.rate() == 2.0
    line = drawn(out)[-1]
    assert "60/100" in line and "60%" in line and "<00:20" in line and "2.00item/s" in line
    clock.t += 20.0
    bar.update(40)
    assert bar.eta() == 0.0 and "100/100" in drawn(out)[-1]
    bar.close()
    assert out.getvalue().endswith("\n")


def test_redraws_are_rate_limited_but_the_last_one_always_draws():
    clock, out = Clock(), io.StringIO()
    bar = Progress(10, stream=out, clock=clock, min_interval=5.0)
    for _ in range(9):
        clock.t += 0.1
        bar.update(1)
    assert len(drawn(out)) == 1  # the empty bar, drawn when it opened
    bar.update(1)
    assert len(drawn(out)) == 2 and "10/10" in drawn(out)[-1]


def test_updates_past_the_total_are_capped():
    bar = Progress(5, stream=io.StringIO(), clock=Clock())
    bar.update(3)
    bar.update(4)
    assert bar.done == 5 and bar.eta() == 0.0


def test_no_stream_draws_nothing_but_still_counts():
    bar = Progress(10, initial=2, stream=None, clock=Clock())
    bar.update(3)
    bar.close()
    assert bar.done == 5 and not bar._tty
