"""The transition of the settlement speed B with acceleration, across runs
(analysis.transition): the hinge and step fits, and where their names are re-exported."""

import ast
from pathlib import Path

import numpy as np
import pytest

from analysis.transition import fit_step, fit_transition

ANALYSIS = Path(__file__).resolve().parent.parent / "analysis"


# --- transition ---------------------------------------------------------------------------


def hinge_data(seed, n_runs=40, c=1.4, noise=0.02):
    rng = np.random.default_rng(seed)
    acc = rng.uniform(0.5, 2.5, n_runs)
    B = 0.1 + np.where(acc < c, 0.05, 0.5) * (acc - c) + rng.normal(0.0, noise, n_runs)
    return acc, B


def test_transition_recovers_breakpoint_within_its_uncertainty():
    acc, B = hinge_data(seed=21)
    fit = fit_transition(acc, B)
    lo, hi = fit.breakpoint_interval
    assert lo < 1.4 < hi
    assert abs(fit.breakpoint - 1.4) < 3 * fit.breakpoint_se
    assert 0.005 < fit.breakpoint_se < 0.2
    assert not fit.interval_at_bound
    assert abs(fit.slope_below - 0.05) < 4 * fit.se_slope_below
    assert abs(fit.slope_above - 0.5) < 4 * fit.se_slope_above
    assert abs(fit.value - 0.1) < 0.03
    np.testing.assert_allclose(fit.predict(acc), fit.fitted, atol=1e-14)
    assert fit.profile_lr.min() == 0.0


def test_transition_interval_coverage():
    reps = 120
    intervals = [fit_transition(*hinge_data(seed=500 + k)).breakpoint_interval for k in range(reps)]
    covered = sum(lo < 1.4 < hi for lo, hi in intervals)
    # Nominal 95 %; the profile interval of a breakpoint is approximate in small samples.
    assert 0.85 * reps < covered < reps


def test_transition_weights():
    rng = np.random.default_rng(3)
    acc = np.linspace(0.5, 2.5, 30)
    se = np.where(acc > 1.8, 0.08, 0.01)
    B = 0.1 + np.where(acc < 1.4, 0.05, 0.5) * (acc - 1.4) + rng.normal(0.0, se)
    by_se = fit_transition(acc, B, se_B=se)
    by_w = fit_transition(acc, B, weights=1.0 / se**2)
    scaled = fit_transition(acc, B, weights=7.0 / se**2)  # weights are relative
    assert by_se.breakpoint == pytest.approx(by_w.breakpoint, abs=1e-9)
    assert scaled.breakpoint == pytest.approx(by_w.breakpoint, abs=1e-9)
    assert scaled.breakpoint_se == pytest.approx(by_w.breakpoint_se, rel=1e-6)
    assert abs(by_se.breakpoint - 1.4) < 3 * by_se.breakpoint_se
    # The weighted optimum minimises the weighted RSS over the profile.
    assert by_se.wrss <= np.sum((B - fit_transition(acc, B).fitted) ** 2 / se**2) + 1e-12


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(acc=[1.0, 2.0, 3.0], B=[1.0, 2.0, 3.0]), "at least 4"),
        (dict(acc=[1.0, 1.0, 2.0, 2.0, 3.0], B=[1.0, 2.0, 3.0, 4.0, 5.0]), "4 distinct"),
        (dict(acc=[1.0, 2.0, 3.0, 4.0], B=[1.0, 2.0, 3.0, 4.0, 5.0]), "mismatched lengths"),
        (dict(acc=[1.0, 2.0, 3.0, 4.0], B=[1.0, 2.0, 3.0, 4.0], weights=[1, 1, 0, 1]), "> 0"),
        (
            dict(acc=[1.0, 2.0, 3.0, 4.0], B=[1.0, 2.0, 3.0, 4.0], weights=[1] * 4, se_B=[1] * 4),
            "at most one",
        ),
        (dict(acc=[1.0, 2.0, 3.0, 4.0], B=[1.0, 2.0, 3.0, 4.0], level=1.0), "level must lie"),
    ],
)
def test_transition_bad_input(kwargs, match):
    with pytest.raises(ValueError, match=match):
        fit_transition(**kwargs)


# ---- the step between two levels -------------------------------------------------------


def step_data(seed, n_runs=40, c=2.4, low=0.2, high=4.0, noise=0.5):
    rng = np.random.default_rng(seed)
    acc = rng.uniform(0.5, 5.0, n_runs)
    return acc, np.where(acc < c, low, high) + rng.normal(0.0, noise, n_runs)


def brute_force_split(acc, B, w, min_side=2):
    """Weighted RSS of every threshold between distinct accelerations (no cumulative sums)."""
    best = (np.inf, None)
    a = np.unique(acc)
    for lo, hi in zip(a[:-1], a[1:]):
        below = acc <= lo
        if below.sum() < min_side or (~below).sum() < min_side:
            continue
        rss = 0.0
        for side in (below, ~below):
            m = np.sum(w[side] * B[side]) / np.sum(w[side])
            rss += np.sum(w[side] * (B[side] - m) ** 2)
        best = min(best, (rss, (lo, hi)))
    return best


def test_step_recovers_threshold_and_levels():
    acc, B = step_data(seed=4)
    fit = fit_step(acc, B)
    assert fit.gap[0] < 2.4 <= fit.gap[1] + 0.15  # the split sits at the true step
    assert fit.gap[0] <= fit.threshold <= fit.gap[1]
    lo, hi = fit.threshold_interval
    assert lo <= 2.4 <= hi and hi - lo < 1.0
    assert abs(fit.level_below - 0.2) < 4 * fit.se_below
    assert abs(fit.level_above - 4.0) < 4 * fit.se_above
    assert fit.n_below + fit.n_above == 40 and fit.n_below == np.sum(acc < fit.threshold)
    assert fit.r2 > 0.9 and fit.n_boot == 2000
    np.testing.assert_allclose(fit.predict(acc), fit.fitted)
    np.testing.assert_allclose(fit.residuals, B - fit.fitted)


def test_step_interval_coverage():
    reps = 120
    intervals = [fit_step(*step_data(seed=500 + k)).threshold_interval for k in range(reps)]
    covered = sum(lo <= 2.4 <= hi for lo, hi in intervals)
    # Nominal 95 %; a change point's percentile bootstrap runs a little narrow (87 % here).
    assert 0.80 * reps < covered < 0.99 * reps


def test_step_bootstrap_is_its_resamples_fitted_one_by_one():
    """The resamples are split all at once; each gives the threshold that a fit of that
    resample alone gives, so the interval is their quantiles, to the bit."""
    acc, B = step_data(seed=3)
    acc = np.round(acc, 1)  # ties: some resamples have few distinct accelerations
    w = np.random.default_rng(4).uniform(0.5, 2.0, acc.size)
    fit = fit_step(acc, B, weights=w, n_boot=400, seed=5, min_side=3)
    rng = np.random.default_rng(5)
    thresholds = []
    for _ in range(400):
        idx = rng.integers(0, acc.size, acc.size)
        try:
            thresholds.append(fit_step(acc[idx], B[idx], weights=w[idx], n_boot=0,
                                       min_side=3).threshold)
        except ValueError:  # no split of this resample
            pass
    assert fit.n_boot == len(thresholds)
    assert fit.threshold_interval == tuple(np.quantile(thresholds, [0.025, 0.975]))


def test_step_bootstrap_blocks_change_nothing(monkeypatch):
    """The resamples are drawn and split in blocks of rows (memory bounded for many
    runs); blocks of one, three and 499 of the 500 rows give the same interval to the bit."""
    import analysis.transition as transition
    acc, B = step_data(seed=6)
    whole = fit_step(acc, B, n_boot=500, seed=2)
    for rows in (1, 3, 499):
        monkeypatch.setattr(transition, "_BOOT_BLOCK", rows * acc.size)
        fit = fit_step(acc, B, n_boot=500, seed=2)
        assert (fit.threshold_interval, fit.n_boot) == (whole.threshold_interval, whole.n_boot)


def test_step_is_the_least_squares_split():
    rng = np.random.default_rng(8)
    for _ in range(20):
        acc = np.round(rng.uniform(0.0, 4.0, 25), 1)  # ties: splits only between values
        B = rng.normal(0.0, 1.0, 25) + (acc > rng.uniform(1, 3))
        w = rng.uniform(0.5, 2.0, 25)
        fit = fit_step(acc, B, weights=w, n_boot=0)
        rss, gap = brute_force_split(acc, B, w)
        assert fit.wrss == pytest.approx(rss, rel=1e-9, abs=1e-12)
        assert fit.gap == gap
        assert np.isnan(fit.threshold_interval[0]) and fit.n_boot == 0


def test_step_exact_data_and_weights():
    acc = np.array([0.5, 1.0, 1.5, 2.0, 3.0, 3.5, 4.0])
    B = np.where(acc < 2.5, 1.0, 5.0)
    fit = fit_step(acc, B, n_boot=200)
    assert fit.gap == (2.0, 3.0) and fit.threshold == 2.5
    assert fit.level_below == 1.0 and fit.level_above == 5.0
    assert fit.wrss == 0.0 and fit.r2 == 1.0
    # a resample's step lies between its highest run below and lowest above, (0.5 + 3) / 2
    # to (2 + 4) / 2, but for the few resamples of one level only (any split fits them:
    # the first is taken), within the lows (from 0.75) or the highs (up to 3.75)
    lo, hi = fit.threshold_interval
    assert 0.75 <= lo <= 2.5 <= hi <= 3.75
    # integer weights act as repeated runs; se_B is the shorthand for 1 / se^2
    noisy = B + np.array([0.1, -0.2, 0.05, 0.3, -0.1, 0.2, -0.3])
    k = np.array([1, 2, 1, 3, 1, 2, 1])
    by_w = fit_step(acc, noisy, weights=k, n_boot=0)
    by_rep = fit_step(np.repeat(acc, k), np.repeat(noisy, k), n_boot=0)
    assert by_w.threshold == by_rep.threshold
    assert by_w.level_below == pytest.approx(by_rep.level_below)
    assert by_w.level_above == pytest.approx(by_rep.level_above)
    by_se = fit_step(acc, noisy, se_B=1.0 / np.sqrt(k), n_boot=0)
    assert by_se.level_below == pytest.approx(by_w.level_below)
    # reproducible bootstrap
    a, b = step_data(seed=2)
    assert fit_step(a, b, seed=3).threshold_interval == fit_step(a, b, seed=3).threshold_interval


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(acc=[1.0, 2.0, 3.0], B=[1.0, 2.0, 3.0]), "no split"),
        (dict(acc=[1.0, 1.0, 1.0, 2.0], B=[1.0, 2.0, 3.0, 4.0]), "no split"),
        (dict(acc=[1.0, 2.0, 3.0, 4.0], B=[1.0, 2.0, 3.0]), "mismatched lengths"),
        (dict(acc=[1.0, 2.0, np.nan, 4.0], B=[1.0, 2.0, 3.0, 4.0]), "finite"),
        (dict(acc=[1.0, 2.0, 3.0, 4.0], B=[1.0, 2.0, 3.0, 4.0], n_boot=-1), "n_boot"),
        (dict(acc=[1.0, 2.0, 3.0, 4.0], B=[1.0, 2.0, 3.0, 4.0], min_side=0), "min_side"),
        (dict(acc=[1.0, 2.0, 3.0, 4.0], B=[1.0, 2.0, 3.0, 4.0], weights=[1, 1, -1, 1]), "> 0"),
    ],
)
def test_step_bad_input(kwargs, match):
    with pytest.raises(ValueError, match=match):
        fit_step(**kwargs)


# ---- homes and re-exports ----------------------------------------------------------------


def test_moved_names_are_re_exported_from_their_old_modules():
    """The names that moved out of analysis.settlement and analysis.figures still import
    from there (the same objects), and each module lists them in its __all__."""
    import analysis.causality
    import analysis.fields
    import analysis.figures
    import analysis.settlement
    import analysis.summary
    import analysis.transition

    moved = {
        analysis.settlement: (analysis.transition, ("fit_transition", "fit_step", "TransitionFit", "StepFit")),
        analysis.figures: (None, {
            "transition_fits": analysis.transition, "group_label": analysis.transition,
            "CONFINEMENT_LABELS": analysis.transition, "grain_maps": analysis.fields,
            "field_maps": analysis.fields, "residual_displacement": analysis.fields,
            "model_estimates": analysis.causality, "cycle_series": analysis.summary,
            "paired_cycles": analysis.summary}),
    }
    for old, (home, names) in moved.items():
        homes = names if isinstance(names, dict) else {name: home for name in names}
        for name, new in homes.items():
            assert getattr(old, name) is getattr(new, name), (old.__name__, name)
            assert name in old.__all__ and name in new.__all__, (old.__name__, new.__name__, name)
    for module in (analysis.causality, analysis.fields, analysis.figures, analysis.settlement,
                   analysis.summary, analysis.transition):
        assert all(hasattr(module, name) for name in module.__all__), module.__name__


def _analysis_imports(path: Path) -> set[str]:
    """The analysis modules that ``path`` imports, at the top or inside functions."""
    out = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.ImportFrom):
            module = node.module or ""
            if node.level == 0 and (module == "analysis" or module.startswith("analysis.")):
                module = module[len("analysis"):].lstrip(".")
            elif node.level != 1:
                continue
            out.update([module.split(".")[0]] if module else [a.name for a in node.names])
        elif isinstance(node, ast.Import):
            out.update(a.name.split(".")[1] for a in node.names if a.name.startswith("analysis."))
    return {n for n in out if (ANALYSIS / f"{n}.py").is_file()}


def test_analysis_modules_import_no_cycle():
    """No import cycle among analysis/*.py (imports inside functions count): in particular
    analysis.transition does not import analysis.settlement, which re-exports from it."""
    graph = {p.stem: _analysis_imports(p) - {p.stem} for p in ANALYSIS.glob("*.py")
             if p.stem != "__init__"}
    assert "settlement" not in graph["transition"]
    assert "transition" in graph["settlement"] and "fields" in graph["figures"]
    done: set[str] = set()

    def visit(module: str, path: tuple[str, ...]) -> None:
        assert module not in path, f"import cycle: {' -> '.join(path + (module,))}"
        if module in done:
            return
        for dep in sorted(graph.get(module, ())):
            visit(dep, path + (module,))
        done.add(module)

    for module in sorted(graph):
        visit(module, ())
