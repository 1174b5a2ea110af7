"""Progress output: a bar on a terminal, plain rate-limited lines in logs (CI, sweeps)."""

import io
import re

from tigrain.run import ProgressObserver

CONTROL = re.compile(r"[\r\x1b]")  # carriage returns and ANSI escapes


class FakeTTY(io.StringIO):
    def isatty(self):
        return True


def feed(obs, total=50):
    obs.on_progress(0.1, 1.0, {"phase": "deposition", "setup_time": 0.1})
    for c in range(1, total + 1):
        obs.on_progress(c, total, {"phase": "loading", "time": c / 30, "steps_per_s": 1e4})
    obs.close()


def test_plain_lines_when_not_a_terminal():
    out = io.StringIO()
    feed(ProgressObserver(out, every_s=3600.0))
    text = out.getvalue()
    assert not CONTROL.search(text)
    lines = text.splitlines()
    # rate-limited: the first line of each phase and the last one, nothing in between
    assert lines[0].startswith("[deposition]")
    assert [ln for ln in lines if ln.startswith("[loading]")] == [
        lines[1], lines[-1]] and "cycle 50/50" in lines[-1] and "ETA 0 s" in lines[-1]
    assert "steps/s" in lines[-1] and "t = 1.667 s" in lines[-1]


def test_a_bar_on_a_terminal():
    out = FakeTTY()
    feed(ProgressObserver(out, every_s=3600.0))
    text = out.getvalue()
    assert "\r" in text and "50/50" in text and "cycle" in text
    assert "steps/s" in text


def test_each_phase_says_so_at_once_whatever_the_clock(monkeypatch):
    """The first line of a phase does not wait for the rate limit, however small the
    monotonic clock still is (it counts from the machine's boot on Linux: a machine up
    for less than ``every_s`` once lost the first line of every phase)."""
    import tigrain.run as run_mod

    now = [5.0]
    monkeypatch.setattr(run_mod.wallclock, "perf_counter", lambda: now[0])
    out = io.StringIO()
    obs = ProgressObserver(out, every_s=3600.0)
    obs.on_progress(0.1, 1.0, {"phase": "deposition", "setup_time": 0.1})
    now[0] = 6.0
    obs.on_progress(0.2, 1.0, {"phase": "deposition", "setup_time": 0.2})  # rate-limited
    obs.on_progress(1, 10, {"phase": "loading", "time": 0.03, "steps_per_s": 1e4})
    lines = out.getvalue().splitlines()
    assert len(lines) == 2, lines
    assert lines[0].startswith("[deposition] simulated 0.1 s")
    assert lines[1].startswith("[loading] cycle 1/10")
