# ---
# jupyter:
#   jupytext:
#     formats: py:percent
#     text_representation:
#       extension: .py
#       format_name: percent
#   kernelspec:
#     display_name: Python 3 (ipykernel)
#     language: python
#     name: python3
# ---

# %% [markdown]
# # Settlement speed against acceleration: partially vs fully confined
#
# Reproduces the paper's figure `ouv_B_Acc` (section 2.3): the settlement speed `B` of the
# log law `h = A + B ln N` against the peak sleeper acceleration, for partially confined
# beds (sleeper width fraction 0.5) and fully confined ones (1.0). The paper (claim 2)
# finds `B` growing with acceleration and, for partial confinement, a sharp rise near
# 1.4 g; a continuous two-segment (hinge) fit gives the breakpoint with a
# profile-likelihood interval when a group has at least 4 runs. It also prints the
# permanent contact loss against acceleration (claim 3: about 20 % more loss at 40 Hz
# than at 20 Hz, dF = 1.5 kN).
#
# Inputs (environment): `TIGRAIN_RUNS` (folder or files, separated by `:`; default
# `runs/`), `TIGRAIN_FIGURES` (default `figures/` next to the first run), `TIGRAIN_SMOKE=1`
# (quick pass: at most 6 runs), `TIGRAIN_N_MIN` (log-law window start, default 1),
# `TIGRAIN_ACC` (`acc_harmonic_g` default, the load-frequency amplitude; `acc_median_g` or
# `acc_max_g`, the raw peak |a|).

# %%
import os
from pathlib import Path

from analysis import figures
from analysis.notebook import figures_dir, recording_paths, smoke
from analysis.io import load_run
from analysis.summary import summarize_run
from analysis.transition import CONFINEMENT_LABELS, TransitionFit, group_label, transition_fits

SMOKE = smoke()
RUNS = os.environ.get("TIGRAIN_RUNS", "runs")
N_MIN = float(os.environ.get("TIGRAIN_N_MIN", "1"))
ACC = os.environ.get("TIGRAIN_ACC", "acc_harmonic_g")



paths = recording_paths(RUNS)
if not paths:
    raise FileNotFoundError(f"no recordings in TIGRAIN_RUNS={RUNS!r}; make some with `tigrain run` or `tigrain sweep`")
if SMOKE:
    paths = paths[:6]
FIGURES = figures_dir(paths)
runs = [load_run(p) for p in paths]

summaries = [summarize_run(run, n_min=N_MIN) for run in runs]
print(f"{len(runs)} run(s); figures to {FIGURES}")

# %% [markdown]
# ## The two confinements
#
# Runs are split by `sleeper.width_fraction`: 0.5 (partially confined, the paper's main
# case) and 1.0 (fully confined).

# %%
groups = {0.5: [], 1.0: []}
for s in summaries:
    wf = s.get("width_fraction")
    key = min(groups, key=lambda k: abs(k - float(wf))) if wf is not None else None
    if key is not None and abs(key - float(wf)) < 1e-9:
        groups[key].append(s)
for key, group in groups.items():
    print(f"{CONFINEMENT_LABELS[key]} (width fraction {key:g}): {len(group)} run(s)")
    for s in sorted(group, key=lambda s: s.get(ACC) or 0.0):
        se = "-" if s.get("se_B_hac_m") is None else f"{s['se_B_hac_m'] * 1e3:.2g}"
        B = "-" if s["B_m"] is None else f"{s['B_m'] * 1e3:.4g} +- {se} mm (HAC)"
        acc = "-" if s.get(ACC) is None else f"{s[ACC]:.3g} g"
        print(f"   f = {s['frequency_hz']:g} Hz, dF = {s['dF_N']:g} N: {ACC} = {acc}, B = {B}"
              + (f" (no fit: {s['law_error']})" if s["law_error"] else ""))
    if not group:
        print("   (no run: this confinement is missing from the comparison)")

# %% [markdown]
# ## Figure `ouv_B_Acc` with the transition

# %%
fits = transition_fits(summaries, acc_key=ACC, min_runs=4)
for key, fit in fits.items():
    if isinstance(fit, TransitionFit):
        lo, hi = fit.breakpoint_interval
        print(f"{group_label(key)}: breakpoint {fit.breakpoint:.3g} g "
              f"({100 * fit.level:.0f} % interval {lo:.3g}-{hi:.3g}{', at bound' if fit.interval_at_bound else ''}); "
              f"slopes {fit.slope_below * 1e3:.3g} +- {fit.se_slope_below * 1e3:.2g} and "
              f"{fit.slope_above * 1e3:.3g} +- {fit.se_slope_above * 1e3:.2g} mm/g "
              f"(paper: transition near 1.4 g)")
    else:
        print(f"{group_label(key)}: no transition fit ({fit})")
# The step model: B at two levels either side of one acceleration (a bed that holds or
# gives way); the hinge above smears a step over the gap between the two groups of runs.
steps = transition_fits(summaries, acc_key=ACC, min_runs=4, model="step")
for key, step in steps.items():
    if isinstance(step, str):
        print(f"{group_label(key)}: no step fit ({step})")
        continue
    lo, hi = step.threshold_interval
    print(f"{group_label(key)}: step at {step.threshold:.3g} g (between runs at {step.gap[0]:.3g} and "
          f"{step.gap[1]:.3g} g; bootstrap {100 * step.level:.0f} %: {lo:.3g}-{hi:.3g}); B = "
          f"{step.level_below * 1e3:.3g} +- {step.se_below * 1e3:.2g} mm below, "
          f"{step.level_above * 1e3:.3g} +- {step.se_above * 1e3:.2g} mm above")
fig_B = figures.plot_B_acceleration(summaries, acc_key=ACC, fits=fits, steps=steps)
figures.save(fig_B, FIGURES / "B_acceleration.png")
fig_B

# %% [markdown]
# ## Permanent contact loss against acceleration (claim 3)

# %%
def num(x, spec="g", unit=""):
    return "-" if x is None else f"{x:{spec}}{unit}"


for s in sorted(summaries, key=lambda s: (s.get("dF_N") or 0.0, s.get("frequency_hz") or 0.0)):
    print(f"f = {num(s['frequency_hz'])} Hz, dF = {num(s['dF_N'])} N, width {num(s['width_fraction'])}: "
          f"acceleration {num(s['acc_harmonic_g'], '.3g', ' g')} at the load frequency "
          f"(peak |a| {num(s['acc_median_g'], '.3g', ' g')}), loss {num(s['contact_loss_percent'], '.3g', ' %')}")
pair = {s["frequency_hz"]: s for s in summaries
        if s.get("dF_N") is not None and abs(s["dF_N"] - 1500.0) < 1e-6 and s.get("width_fraction") == 0.5}
if 20.0 in pair and 40.0 in pair and None not in (pair[20.0]["contact_loss_percent"], pair[40.0]["contact_loss_percent"]):
    print(f"dF = 1.5 kN, partially confined: loss {pair[40.0]['contact_loss_percent']:.3g} % at 40 Hz against "
          f"{pair[20.0]['contact_loss_percent']:.3g} % at 20 Hz (paper: about 20 % more at 40 Hz)")
else:
    print("the paper's comparison needs partially confined runs at 20 and 40 Hz with dF = 1.5 kN: not all present")
