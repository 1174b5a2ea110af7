"""The rows of `docs/results.md`'s 1000-cycle Table 1 tables, read from the recordings.

    python -m benchmarks.long_run_rows RUN.rrd [RUN.rrd ...]

For each recording: the sweep's readings (``analysis.readings.readings``: the log law over
all cycles, both Granger tests at ``l = N / 100``, the contact loss), the log law's ``B``
over cycles 1-100 and 100-N (``analysis.settlement.fit_log_law``), the median and largest
peak acceleration over the cycles, the cycle settlement at N = 10, 100 and the last cycle,
and the permanent contacts at N = 1, 100 and the last; printed as one Markdown row each,
with the paper's chi2 (``analysis.table.PAPER_TABLE_1``). Taichi-free.

Its numbers: docs/results.md, 'Table 1's 20 Hz row at the paper's 1000 cycles' and
'Table 1 at 1000 cycles: the nine runs'.
"""

import sys
from pathlib import Path

import numpy as np

from analysis.io import load_run
from analysis.settlement import fit_log_law
from analysis.table import PAPER_TABLE_1
from analysis.readings import readings

HEADER = ("| f Hz | dF kN | paper chi2 | F joint | reject | F z->h | reject | B mm (HAC se) | r2 "
          "| B, cycles 1-100 / 100-N | peak a g, median (max) | settlement at N = 10 / 100 / "
          "last, mm | permanent contacts at N = 1 / 100 / last | contact loss % | N |")


def at(n: np.ndarray, v: np.ndarray, cycle: int) -> float:
    """The value of cycle ``cycle`` (the last one if the run is shorter)."""
    k = np.searchsorted(n, cycle)
    return float(v[min(k, len(v) - 1)])


def row(path: Path) -> str:
    run = load_run(path)
    r = readings(run)
    n, h = run.cycle_series("/cycles/settlement")
    _, z = run.cycle_series("/cycles/permanent_contacts")
    _, a = run.cycle_series("/cycles/peak_acceleration")
    last = int(n[-1])
    early = fit_log_law(n, h, 1, 100).B
    late = fit_log_law(n, h, 100, last).B
    f, dF = r["frequency_hz"], r["dF_N"] / 1e3
    paper = next((c for (pf, pd), c in PAPER_TABLE_1.items()
                  if abs(pf - f) < 1e-6 and abs(pd - dF) < 1e-6), None)

    def yes(x):
        return "yes" if x else "no"

    cells = [
        f"{f:g}", f"{dF:g}", "-" if paper is None else f"{paper:.2f}",
        f"{r['joint_F']:.2f}", yes(r["joint_reject"]),
        f"{r['directional_F']:.2f}", yes(r["directional_reject"]),
        f"{1e3 * r['B_m']:.2f} ({1e3 * r['se_B_hac_m']:.2f})", f"{r['r2']:.2f}",
        f"{1e3 * early:.2f} / {1e3 * late:.2f}",
        f"{np.median(a):.2f} ({a.max():.2f})",
        " / ".join(f"{1e3 * at(n, h, c):.2f}" for c in (10, 100, last)),
        " / ".join(f"{at(n, z, c):.1f}" for c in (1, 100, last)),
        f"{r['contact_loss_percent']:.1f}", str(last),
    ]
    return "| " + " | ".join(cells) + " |"


def main(paths: list[str]) -> int:
    if not paths:
        print(__doc__, file=sys.stderr)
        return 2
    print(HEADER)
    print("|" + " --- |" * HEADER.count(" |"))
    for p in paths:
        print(row(Path(p)))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
