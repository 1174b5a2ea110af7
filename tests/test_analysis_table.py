"""The paper's Table 1 layout (analysis.table) from run summaries."""

import csv
import io

import pytest

from analysis.table import COLUMNS, PAPER_TABLE_1, format_table, table_csv, table_rows


def summaries():
    out = []
    for k, ((f, d), chi2) in enumerate(PAPER_TABLE_1.items()):
        out.append(
            {
                "frequency_hz": f,
                "dF_N": d * 1000.0,
                "joint_F": chi2 / 2 + k,
                "joint_critical": 37.566,
                "joint_reject": True,
                "directional_F": 10.0 + k,
                "directional_critical": 23.209,
                "directional_reject": k % 2 == 0,
                "lags": 10,
                "n_cycles": 1000,
                "B_m": 2e-4 * (k + 1),
                "se_B_hac_m": 3e-7,
                "acc_harmonic_g": 0.3 + 0.1 * k,
                "acc_max_g": 0.5 + 0.1 * k,
                "contact_loss_percent": 5.0 + k,
            }
        )
    return out[::-1]  # arbitrary order in, sorted out


def test_rows_sorted_with_paper_values_and_units():
    rows = table_rows(summaries())
    assert [(r["frequency_hz"], r["dF_kN"]) for r in rows] == list(PAPER_TABLE_1)
    assert [r["paper_chi2"] for r in rows] == list(PAPER_TABLE_1.values())
    assert rows[0]["B_mm"] == pytest.approx(0.2) and rows[0]["se_B_hac_mm"] == pytest.approx(3e-4)


def test_unknown_case_has_no_paper_value():
    rows = table_rows([{"frequency_hz": 25.0, "dF_N": 1000.0}, {"dF_N": 500.0}])
    assert rows[0]["paper_chi2"] is None and rows[0]["joint_F"] is None
    assert rows[1]["frequency_hz"] is None  # runs without a frequency sort last


def test_text_layout_prints_frequency_once_per_group():
    text = format_table(summaries())
    lines = text.splitlines()
    assert lines[0].startswith("=") and lines[2].startswith("-") and lines[-1].startswith("=")
    body = lines[3:-1]
    assert len(body) == 9
    first = [line.split()[0] for line in body]
    # The frequency only on the first row of its group; then the row starts with dF.
    assert first == ["20", "1", "1.5", "30", "1", "1.5", "40", "1", "1.5"]
    assert "621.57" in body[0] and "685.42" in body[8]
    assert "F joint" in lines[1] and "chi2 (paper)" in lines[1]
    assert body[0].split()[-8:-6] == ["yes", "10"]
    assert "acc harmonic (g)" in lines[1] and body[0].split()[-3:-1] == ["0.3", "0.5"]


def test_csv_round_trip():
    text = table_csv(summaries())
    rows = list(csv.DictReader(io.StringIO(text)))
    assert list(rows[0]) == [c.key for c in COLUMNS]
    assert len(rows) == 9
    assert float(rows[4]["frequency_hz"]) == 30.0 and float(rows[4]["paper_chi2"]) == 750.91
    assert rows[4]["joint_reject"] == "True"
    missing = list(csv.DictReader(io.StringIO(table_csv([{"frequency_hz": 20.0}]))))
    assert missing[0]["joint_F"] == "" and missing[0]["frequency_hz"] == "20.0"


def test_csv_written_to_path(tmp_path):
    target = tmp_path / "table1.csv"
    text = table_csv(summaries(), target)
    assert target.read_text(encoding="utf-8") == text
