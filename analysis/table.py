"""The paper's Table 1 ("Causality measure for different excitations") from run summaries.

The paper lists, for ``f`` in {20, 30, 40} Hz and ``dF`` in {0.5, 1, 1.5} kN, one
``chi^2`` value (its causality measure ``F``, joint reading, ``l = N/100``, N = 1000). The
table here keeps that layout (frequency, force amplitude, the paper's value) and adds our
readings from :func:`analysis.summary.summarize_run`: both Granger readings with their
critical values and decisions, the settlement speed ``B``, the peak acceleration and the
permanent contact loss. Text output prints the frequency once per group, as the paper does;
CSV output repeats it on every row.
"""

from __future__ import annotations

import csv
import io
import os
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from typing import Any

__all__ = ["PAPER_TABLE_1", "COLUMNS", "table_rows", "format_table", "table_csv"]

#: The paper's Table 1: (frequency in Hz, dF in kN) -> its chi^2 causality measure.
PAPER_TABLE_1: dict[tuple[float, float], float] = {
    (20.0, 0.5): 621.57,
    (20.0, 1.0): 227.61,
    (20.0, 1.5): 457.06,
    (30.0, 0.5): 634.34,
    (30.0, 1.0): 750.91,
    (30.0, 1.5): 640.1,
    (40.0, 0.5): 703.2,
    (40.0, 1.0): 430.9,
    (40.0, 1.5): 685.42,
}


@dataclass(frozen=True)
class Column:
    """One table column: its CSV key, text header and value formatter."""

    key: str
    header: str
    fmt: Callable[[Any], str]


def _num(spec: str) -> Callable[[Any], str]:
    return lambda x: "-" if x is None else format(x, spec)


def _int(x: Any) -> str:
    return "-" if x is None else str(int(x))


def _flag(x: Any) -> str:
    return "-" if x is None else ("yes" if x else "no")


#: Columns in order. Units: f in Hz, dF in kN, B in mm per e-fold of cycles, acceleration
#: in g, contact loss in %.
COLUMNS: tuple[Column, ...] = (
    Column("frequency_hz", "f (Hz)", _num("g")),
    Column("dF_kN", "dF (kN)", _num("g")),
    Column("paper_chi2", "chi2 (paper)", _num(".2f")),
    Column("joint_F", "F joint", _num(".2f")),
    Column("joint_critical", "crit(2l)", _num(".2f")),
    Column("joint_reject", "rej(2l)", _flag),
    Column("directional_F", "F z->h", _num(".2f")),
    Column("directional_critical", "crit(l)", _num(".2f")),
    Column("directional_reject", "rej(l)", _flag),
    Column("lags", "l", _int),
    Column("n_cycles", "N", _int),
    Column("B_mm", "B (mm)", _num(".4g")),
    Column("se_B_hac_mm", "se_hac (mm)", _num(".2g")),
    Column("acc_harmonic_g", "acc harmonic (g)", _num(".3g")),
    Column("acc_max_g", "acc max (g)", _num(".3g")),
    Column("contact_loss_percent", "loss (%)", _num(".3g")),
)


def _paper_value(frequency, dF_kN) -> float | None:
    if frequency is None or dF_kN is None:
        return None
    for (f, d), chi2 in PAPER_TABLE_1.items():
        if abs(f - float(frequency)) < 1e-6 and abs(d - float(dF_kN)) < 1e-6:
            return chi2
    return None


def _scaled(x, factor: float):
    return None if x is None else float(x) * factor


def table_rows(summaries: Iterable[Mapping[str, Any]]) -> list[dict[str, Any]]:
    """Rows of the table (dicts keyed by :data:`COLUMNS` keys), sorted by ``f`` then ``dF``.

    Parameters
    ----------
    summaries : iterable of dict
        Outputs of :func:`analysis.summary.summarize_run` (``dF_N`` in N, ``B_m`` and
        ``se_B_hac_m`` in m; missing keys read as None).

    Returns
    -------
    list of dict
        With ``paper_chi2`` the paper's value for the same (f, dF) when it has one.
    """
    rows = []
    for s in summaries:
        dF_kN = _scaled(s.get("dF_N"), 1e-3)
        row = {
            "frequency_hz": s.get("frequency_hz"),
            "dF_kN": dF_kN,
            "paper_chi2": _paper_value(s.get("frequency_hz"), dF_kN),
            "B_mm": _scaled(s.get("B_m"), 1e3),
            "se_B_hac_mm": _scaled(s.get("se_B_hac_m"), 1e3),
        }
        for col in COLUMNS:
            row.setdefault(col.key, s.get(col.key))
        rows.append(row)

    def order(r):
        f, d = r["frequency_hz"], r["dF_kN"]
        return (f is None, f or 0.0, d is None, d or 0.0)

    return sorted(rows, key=order)


def format_table(summaries: Iterable[Mapping[str, Any]]) -> str:
    """The table as fixed-width text, the frequency printed once per group (as the paper).

    F columns are the causality measure ``(N - 2l - 2) ln(Sigma_e / Sigma_eps)``; "crit"
    columns the chi-square critical values at each summary's ``alpha``; "rej" whether the
    non-causality hypothesis is rejected.
    """
    rows = table_rows(summaries)
    cells = []
    previous_f = object()
    for r in rows:
        line = [col.fmt(r[col.key]) for col in COLUMNS]
        if r["frequency_hz"] == previous_f:
            line[0] = ""
        previous_f = r["frequency_hz"]
        cells.append(line)
    headers = [col.header for col in COLUMNS]
    widths = [max([len(h)] + [len(c[k]) for c in cells]) for k, h in enumerate(headers)]

    def join(items):
        return "  ".join(item.rjust(w) for item, w in zip(items, widths, strict=True))

    rule = "=" * len(join(headers))
    lines = [rule, join(headers), "-" * len(rule)] + [join(c) for c in cells] + [rule]
    return "\n".join(lines) + "\n"


def table_csv(
    summaries: Iterable[Mapping[str, Any]], path: str | os.PathLike[str] | None = None
) -> str:
    """The table as CSV text (header = :data:`COLUMNS` keys, empty cells for None).

    If ``path`` is given the text is also written there.
    """
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow([col.key for col in COLUMNS])
    for r in table_rows(summaries):
        writer.writerow(["" if r[col.key] is None else r[col.key] for col in COLUMNS])
    text = buf.getvalue()
    if path is not None:
        with open(path, "w", encoding="utf-8", newline="") as fh:
            fh.write(text)
    return text
