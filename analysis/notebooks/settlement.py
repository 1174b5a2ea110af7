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
# # Settlement law: h(N) = A + B ln N
#
# Reproduces the paper's settlement readings (section 2.3, "Settlement in terms of
# acceleration and loss of contacts"): the cycle-averaged settlement of every run with the
# logarithmic law `h_max(N) = A + B ln N` (claim 1), the competing laws ranked by AIC, and
# figure `Acc` (settlement and number of contacts against the cycles at different
# frequencies; the paper shows dF = 1.5 kN and about 25 cycles).
#
# Inputs (environment):
#
# * `TIGRAIN_RUNS`: a folder of recordings (`*.rrd`) or files, several separated by the
#   path separator (`:` on Linux); default `runs/`.
# * `TIGRAIN_FIGURES`: where the PNG figures go; default `figures/` next to the first run.
# * `TIGRAIN_SMOKE=1`: a quick pass (at most 3 runs, fewer laws), for tests.
# * `TIGRAIN_N_MIN`: first cycle of the fit window (default 1).

# %%
import os
from pathlib import Path

from analysis import figures
from analysis.notebook import figures_dir, recording_paths, smoke
from analysis.io import load_run
from analysis.settlement import compare_laws
from analysis.summary import cycle_series
from tigrain.io.schema import CYCLE_PATHS

SMOKE = smoke()
RUNS = os.environ.get("TIGRAIN_RUNS", "runs")
N_MIN = float(os.environ.get("TIGRAIN_N_MIN", "1"))



paths = recording_paths(RUNS)
if not paths:
    raise FileNotFoundError(f"no recordings in TIGRAIN_RUNS={RUNS!r}; make some with `tigrain run` or `tigrain sweep`")
if SMOKE:
    paths = paths[:3]
FIGURES = figures_dir(paths)
runs = [load_run(p) for p in paths]
print(f"{len(runs)} run(s); figures to {FIGURES}")

# %% [markdown]
# ## The log law, run by run
#
# `B` is the settlement speed (mm per e-fold of cycles). Per-cycle residuals are
# autocorrelated, so the Newey-West (HAC) error of `B` is the one to quote. Coefficients are
# printed with their HAC errors, lengths in mm (the exponents of the power laws have no unit).

# %%
LAWS = ("log", "power", "shenton") if SMOKE else ("log", "power", "power_offset", "shenton")
#: (law, coefficient) without a unit: the exponents; every other coefficient is a length.
EXPONENTS = {("power", "b"), ("power_offset", "c")}


def coefficient(fit, k: int) -> str:
    """``name = value +- HAC error``, in mm for a length."""
    name, value, se = fit.names[k], fit.params[k], fit.se_hac[k]
    if (fit.law, name) in EXPONENTS:
        return f"{name} = {value:.4g} +- {se:.2g}"
    return f"{name} = {value * 1e3:.4g} +- {se * 1e3:.2g} mm"


for run in runs:
    n, h = cycle_series(run, CYCLE_PATHS["settlement"])
    print(f"{figures.run_label(run)}: {n.size} cycles (coefficients +- their HAC errors)")
    try:
        ranked = compare_laws(n, h, n_min=N_MIN, laws=LAWS)
    except (ValueError, RuntimeError) as exc:
        print(f"   no fit: {exc}")
        continue
    for fit in ranked:
        coefs = ", ".join(coefficient(fit, k) for k in range(len(fit.names)))
        print(f"   {fit.formula:<22} AIC - best = {fit.aic - ranked[0].aic:7.2f}   {coefs}   r2 = {fit.r2:.3f}")
    log = next(f for f in ranked if f.law == "log")
    for name in ("A", "B"):
        value, se, se_hac = (getattr(log, key) for key in (name, f"se_{name}", f"se_{name}_hac"))
        print(f"   log law: {name} = {value * 1e3:.4g} +- {se_hac * 1e3:.2g} mm (HAC, lag "
              f"{log.hac_lags}; classical se {se * 1e3:.2g} mm)")

# %%
fig_settlement = figures.plot_settlement(runs, n_min=N_MIN)
figures.save(fig_settlement, FIGURES / "settlement.png")
fig_settlement

# %% [markdown]
# ## Figure `Acc`: settlement and number of contacts against cycles
#
# The paper compares frequencies at dF = 1.5 kN over about 25 cycles: the contact count
# follows the load (openings and closures every cycle), the settlement grows much faster
# above 1 g, and the permanent contact loss differs by about 20 % (claim 3). Runs at
# dF = 1.5 kN are used when there are some, otherwise all runs.

# %%
at_15 = [r for r in runs if r.scene.get("load.dF") is not None and abs(float(r.scene["load.dF"]) - 1500.0) < 1e-6]
chosen = sorted(at_15 or runs, key=lambda r: float(r.scene.get("load.frequency") or 0.0))
if not at_15:
    print("no run at dF = 1.5 kN: figure Acc drawn with all runs")
fig_acc = figures.plot_response(chosen, max_cycles=25)
figures.save(fig_acc, FIGURES / "response_Acc.png")
fig_acc
