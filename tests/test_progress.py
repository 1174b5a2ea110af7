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
