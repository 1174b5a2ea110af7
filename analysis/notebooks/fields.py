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
# # Where the bed loosens: coordination, solid fraction, openings, residual displacement
#
# Reproduces the paper's figure `sample_contact_density` ((a) coordination number,
# (b) material density) and figure `BC` (b) (residual vertical displacement of the
# grains), with a map of where contacts opened (section 2.3, claim 4: openings and density
# loss concentrate between the sleeper's edge and the wall, and grains flow towards the
# less loaded region).
#
# Maps come from the recording's `/fields` when the run wrote them; otherwise they are
# computed from the grain frames (`analysis.fields.grain_maps`, mean over the loading
# phase) and the residual displacement from the first loading frame and the last frame.
#
# Inputs (environment): `TIGRAIN_RUNS` (folder or files, separated by `:`; default
# `runs/`), `TIGRAIN_FIGURES` (default `figures/` next to the first run), `TIGRAIN_SMOKE=1`
# (quick pass: fewer frames averaged), `TIGRAIN_RUN` (the recording to map; default the
# partially confined run with the most cycles).

# %%
import os
from pathlib import Path

import numpy as np

from analysis import figures
from analysis.fields import field_maps, residual_displacement
from analysis.notebook import figures_dir, recording_paths, smoke
from analysis.io import load_run
from analysis.summary import cycle_series
from tigrain.io.schema import CYCLE_PATHS

SMOKE = smoke()
RUNS = os.environ.get("TIGRAIN_RUNS", "runs")



if os.environ.get("TIGRAIN_RUN"):
    paths = [Path(os.environ["TIGRAIN_RUN"])]
else:
    paths = recording_paths(RUNS)
if not paths:
    raise FileNotFoundError(f"no recordings in TIGRAIN_RUNS={RUNS!r}; make some with `tigrain run` or `tigrain sweep`")
FIGURES = figures_dir(paths)
runs = [load_run(p) for p in paths]


def preference(run):
    partial = abs(float(run.scene.get("sleeper.width_fraction") or 0.0) - 0.5) < 1e-9
    return (partial, cycle_series(run, CYCLE_PATHS["settlement"])[0].size)


run = max(runs, key=preference)
print(f"mapping {run.path}: {figures.run_label(run)}; recorded fields: {sorted(run.fields()) or 'none'}")

# %% [markdown]
# ## Figure `sample_contact_density`: coordination number and solid fraction

# %%
MAX_FRAMES = 5 if SMOKE else None
maps, source = field_maps(run, max_frames=MAX_FRAMES)
print(f"maps: {source}")
fig_maps = figures.plot_field_maps(run, maps=maps, source=source)
figures.save(fig_maps, FIGURES / "fields.png")
sleeper_width = run.geometry().get("sleeper_width")
# the maps' solid fraction is the grains' share of each cell, cells reaching into the free
# surface; the run's bed.solid_fraction is the bed's core below its top layer
print(f"bed.solid_fraction of the run (core below the top layer): "
      f"{run.properties.get('bed.solid_fraction', float('nan')):.3g}")
for name, field in maps.items():
    values = field.values
    x_edges = np.linspace(field.extent[0], field.extent[1], values.shape[1] + 1)
    centres = 0.5 * (x_edges[1:] + x_edges[:-1])
    if sleeper_width is not None and np.any(centres > sleeper_width) and np.any(centres <= sleeper_width):
        under = np.nanmean(values[:, centres <= sleeper_width])
        beside = np.nanmean(values[:, centres > sleeper_width])
        print(f"{name}: mean {under:.3g} under the sleeper, {beside:.3g} between its edge and the wall")
    else:
        print(f"{name}: mean {np.nanmean(values):.3g} (the sleeper spans the whole width)")
fig_maps

# %% [markdown]
# ## Where the contacts opened

# %%
fig_openings = figures.plot_openings(run)
figures.save(fig_openings, FIGURES / "openings.png")
t, pos, _ = run.openings()
if sleeper_width is not None and t.size:
    beside = np.mean(pos[t >= 0, 0] > sleeper_width)
    width = run.geometry()["container_width"]
    print(f"{t.size} openings; {100 * beside:.3g} % of them beside the sleeper "
          f"(that strip is {100 * (1 - sleeper_width / width):.3g} % of the width)")
fig_openings

# %% [markdown]
# ## Figure `BC` (b): residual vertical displacement

# %%
fig_residual = figures.plot_residual_displacement(run)
figures.save(fig_residual, FIGURES / "residual_displacement.png")
outlines, dy, (t0, t1) = residual_displacement(run)
print(f"residual vertical displacement from t = {t0:.3g} s to {t1:.3g} s: "
      f"min {dy.min() * 1e3:.3g} mm, median {np.median(dy) * 1e3:.3g} mm, max {dy.max() * 1e3:.3g} mm")
fig_residual
