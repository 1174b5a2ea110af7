"""How much of a sweep's run time went to anything but the load cycles.

    python -m benchmarks.sweep_setup_time DIR [DIR ...]

Reads each run's log in a sweep's output folder (``DIR/<run id>.log``): the run's wall
time ("completed after X s") and its loading's elapsed time (the last ``[loading]``
progress line). The rest is the set-up (generation, deposition, static load, or restoring
a shared one), compiles and files. Prints one line a folder.

Its numbers: docs/results.md, 'The fully confined map over three beds' (the shared
set-ups' saving).
"""

import re
import sys
from pathlib import Path


def split(folder: Path) -> tuple[int, float, float]:
    runs, total, loading = 0, 0.0, 0.0
    for log in sorted(folder.glob("*.log")):
        text = log.read_text(errors="replace")
        done = re.search(r"completed after ([\d.]+) s", text)
        elapsed = re.findall(r"\[loading\] cycle \d+/\d+.*elapsed (\d+) s", text)
        if done and elapsed:
            runs += 1
            total += float(done.group(1))
            loading += float(elapsed[-1])
    return runs, total, loading


def main(argv: list[str]) -> int:
    if not argv:
        print(__doc__.strip().splitlines()[2].strip(), file=sys.stderr)
        return 2
    for folder in map(Path, argv):
        runs, total, loading = split(folder)
        rest = total - loading
        share = f"{100 * rest / total:.0f} %" if total else "-"
        print(f"{folder}: {runs} runs, wall {total:.0f} s, loading {loading:.0f} s, "
              f"the rest {rest:.0f} s ({share})")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
