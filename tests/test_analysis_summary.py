"""Run summaries (analysis.summary) on duck-typed fake runs made of synthetic arrays."""

from dataclasses import dataclass, field

import numpy as np
import pytest
from test_analysis_causality import COUPLING, simulate_var

from analysis.causality import granger
from analysis.settlement import fit_log_law
from analysis.summary import default_lags, summarize_run


@dataclass
class FakeRun:
    cycles: dict
    scene: dict = field(default_factory=dict)
    stop_reason: str | None = "completed"
    path: str = "runs/fake.rrd"

    def cycle_series(self, name):
        n, values = self.cycles[name]
        return np.asarray(n), np.asarray(values, dtype=float)


SCENE = {
    "load.frequency": 30.0,
    "load.dF": 1500.0,
    "load.F0": 500.0,
    "grains.count": 175,
    "sleeper.width_fraction": 0.5,
    "load.cycles": 1000,
    "solver.dt": 1e-6,
}


def fake_run(n_cycles=1000, seed=1, first=1, b=COUPLING):
    h, z = simulate_var(n_cycles, b=b, seed=seed)
    n = np.arange(first, first + n_cycles)
    acc = 0.8 + 0.1 * np.sin(n / 50.0)
    return FakeRun(
        cycles={
            "/cycles/settlement": (n, h),
            "/cycles/permanent_contacts": (n, z),
            "/cycles/peak_acceleration": (n, acc),
            "/cycles/acceleration_amplitude": (n, 0.5 * acc + 0.01 * (n % 7)),
        },
        scene=dict(SCENE),
    ), (n, h, z, acc)


def test_summary_values():
    run, (n, h, z, acc) = fake_run()
    s = summarize_run(run)
    assert s["frequency_hz"] == 30.0 and s["dF_N"] == 1500.0 and s["F0_N"] == 500.0
    assert s["grains_count"] == 175 and s["width_fraction"] == 0.5 and s["cycles_planned"] == 1000
    assert s["path"] == "runs/fake.rrd" and s["stop_reason"] == "completed"
    assert s["n_cycles"] == 1000 and s["lags"] == 10
    fit = fit_log_law(n, h)
    assert s["B_m"] == pytest.approx(fit.B, rel=1e-12)
    assert s["se_B_hac_m"] == pytest.approx(fit.se_B_hac, rel=1e-12)
    assert s["r2"] == pytest.approx(fit.r2, rel=1e-12) and s["law_error"] is None
    assert s["acc_max_g"] == pytest.approx(acc.max())
    assert s["acc_median_g"] == pytest.approx(np.median(acc))
    assert s["acc_harmonic_g"] == pytest.approx(np.median(0.5 * acc + 0.01 * (n % 7)))
    assert s["contact_loss_percent"] == pytest.approx(100 * (z[0] - z[-1]) / z[0])
    assert 30 < s["contact_loss_percent"] < 50  # ~500 contacts falling to ~300
    for reading, df in (("joint", 20), ("directional", 10)):
        ref = granger(h, z, 10, reading=reading)
        assert s[f"{reading}_F"] == pytest.approx(ref.F, rel=1e-12)
        assert s[f"{reading}_df"] == df
        assert s[f"{reading}_critical"] == pytest.approx(ref.critical)
        assert s[f"{reading}_reject"] is True
    assert s["granger_nobs"] == 990 and s["granger_error"] is None


def test_summary_options():
    run, (n, h, z, _) = fake_run(n_cycles=400)
    s = summarize_run(run, lags=3, n_min=50, alpha=0.05)
    assert s["n_used"] == 351 and s["B_m"] == pytest.approx(fit_log_law(n, h, n_min=50).B)
    assert s["lags"] == 3 and s["joint_df"] == 6
    assert s["joint_F"] == pytest.approx(granger(h, z, 3, alpha=0.05).F)
    assert s["joint_critical"] == pytest.approx(12.5916, abs=1e-4)  # chi2_0.95(6)


def test_default_lags():
    assert default_lags(1000) == 10
    assert default_lags(150) == 1
    assert default_lags(20) == 1


def test_cycles_not_starting_at_one_use_true_cycle_numbers():
    run, (n, h, z, _) = fake_run(n_cycles=300, first=5)
    s = summarize_run(run)
    ref = granger(h, z, 3, first_cycle=5)
    assert s["joint_F"] == pytest.approx(ref.F, rel=1e-12)
    assert s["joint_F"] != pytest.approx(granger(h, z, 3).F, rel=1e-9)


def test_h_and_z_are_paired_on_common_cycles():
    run, (n, h, z, _) = fake_run(n_cycles=300)
    # z recorded one cycle short at the end: the pair uses cycles 1..299.
    run.cycles["/cycles/permanent_contacts"] = (n[:-1], z[:-1])
    s = summarize_run(run)
    assert s["granger_nobs"] == 299 - 2
    assert s["directional_F"] == pytest.approx(granger(h[:-1], z[:-1], 2, reading="directional").F)


def test_gaps_and_short_runs_leave_reasons_not_exceptions():
    run, (n, h, z, _) = fake_run(n_cycles=300)
    keep = n != 100
    run.cycles["/cycles/settlement"] = (n[keep], h[keep])
    s = summarize_run(run)
    assert s["joint_F"] is None and "not consecutive" in s["granger_error"]
    assert s["B_m"] is not None

    short, _ = fake_run(n_cycles=6)
    s = summarize_run(short)
    assert s["joint_F"] is None and "too short" in s["granger_error"]
    assert s["B_m"] is not None and s["n_used"] == 6

    tiny, _ = fake_run(n_cycles=2)
    s = summarize_run(tiny)
    assert s["B_m"] is None and "need at least 3 points" in s["law_error"]


def test_zero_initial_contacts_gives_no_loss():
    run, (n, h, z, _) = fake_run(n_cycles=200)
    run.cycles["/cycles/permanent_contacts"] = (n, np.r_[0.0, z[1:]])
    assert summarize_run(run)["contact_loss_percent"] is None


def test_bad_arguments_raise():
    run, _ = fake_run(n_cycles=200)
    with pytest.raises(ValueError, match="lags must be an integer >= 1"):
        summarize_run(run, lags=0)
    with pytest.raises(ValueError, match="alpha must lie strictly inside"):
        summarize_run(run, alpha=2.0)
