"""A real ``tigrain run assets/scenes/quick.toml`` recording against the contract.

The recording is the shared 5-cycle one of ``tests/recordings.py``. Checked: every
entity of docs/recording.md on its timeline with its unit and the length the
scene's rates give, stable grain ids, the resolved scene, the energy entities (quick.toml
has ``record.energy = true``) with a balance error within the tolerance of
``tests/test_energy.py``, and the field maps.
"""

import numpy as np

import tigrain
import pytest

from analysis.io import load_run
from recordings import SHORT, make, recording
from tigrain.io.schema import ENERGY_PATHS

SCALARS_ON_TIME = {
    "/sleeper/settlement": "m", "/sleeper/force": "N", "/sleeper/acceleration": "m/s2",
    "/contacts/count": "1", "/contacts/boundary_count": "1", "/contacts/permanent": "1",
    "/energy/kinetic": "J", "/energy/potential": "J", "/energy/elastic": "J",
    "/energy/sleeper_kinetic": "J", "/energy/work_load": "J", "/energy/balance_error": "J",
    "/energy/work_gravity_sleeper": "J", "/energy/dissipated_viscous": "J",
    "/energy/dissipated_friction": "J", "/energy/contact_residual": "J",
}
SCALARS_ON_CYCLE = {
    "/cycles/settlement": "m", "/cycles/permanent_contacts": "1",
    "/cycles/peak_acceleration": "g",
}


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    return load_run(recording(tmp_path_factory, *SHORT))


def test_identity_and_scene(run):
    assert run.application_id == "tigrain" and run.ok and run.stop_reason == "completed"
    assert run.schema_version == tigrain.SCHEMA_VERSION == 3
    assert run.scene["grains.count"] == 40 and run.scene["load.cycles"] == 5
    assert "[grains]" in run.scene_toml


def test_setup_phase_times_without_damping(run):
    from analysis.readings import setup_damped

    for phase in ("deposition", "static"):
        assert 0 < run.properties[f"setup.{phase}_time_s"] < run.scene["protocol.max_time"]
        assert f"setup.{phase}_damped_from_s" not in run.properties
    assert setup_damped(run.properties) is False


def test_scalars_on_time_at_the_scene_rate(run):
    cycles, per_cycle = run.scene["load.cycles"], run.scene["record.samples_per_cycle"]
    f = run.scene["load.frequency"]
    for path, unit in SCALARS_ON_TIME.items():
        assert run.unit(path) == unit, path
        assert "time" in run.timelines(path), path
        t, v = run.series(path)
        loading = t > 0
        assert loading.sum() == cycles * per_cycle, path
        assert np.all(np.isfinite(v)), path
    t, _ = run.series("/sleeper/force")
    np.testing.assert_allclose(t[t > 0][-1], cycles / f, rtol=0, atol=1e-9)  # ns stored


def test_scalars_on_cycle(run):
    for path, unit in SCALARS_ON_CYCLE.items():
        assert run.unit(path) == unit, path
        n, v = run.cycle_series(path)
        np.testing.assert_array_equal(n, np.arange(1, run.scene["load.cycles"] + 1))
        assert np.all(np.isfinite(v))


def test_geometry_frames_and_stable_ids(run):
    t, pos, ang = run.grain_frames()
    # frames at t > 0 at the frame rate, the set-up phases at t < 0 ending on t = 0
    assert (t > 0).sum() == run.scene["load.cycles"] * run.scene["record.frames_per_cycle"]
    assert (t == 0).any() and (t < 0).any()
    assert pos.shape[1:] == (40, 2) and ang.shape[1:] == (40,)
    verts, counts = run.grain_shapes()
    assert len(counts) == 40
    geo = run.geometry()
    assert geo["container_width"] == run.scene["container.width"]
    ts, ys = run.sleeper_frames()
    assert (ts > 0).sum() == (t > 0).sum() and ts[-1] == t[-1]  # the sleeper from placement on
    assert "/world/walls" in run.entities() and "/contacts/pairs" in run.entities()
    _, count = run.grain_contact_counts()  # from each frame's pairs
    tc, total = run.series("/contacts/count")
    tb, boundary = run.series("/contacts/boundary_count")
    # every grain-grain contact has two grain ends, a grain-boundary one one
    at = np.searchsorted(tc, t[t > 0])
    assert np.array_equal(count[t > 0].sum(axis=1), 2 * total[at] + boundary[at])
    to, pts, pairs = run.openings()
    assert len(to) == len(pts) == len(pairs) > 0


def test_energy_balance_is_recorded_and_small(run):
    _, err = run.series("/energy/balance_error")
    _, work = run.series("/energy/work_load")
    t, _ = run.series("/energy/work_load")
    loading = t > 0
    assert np.abs(err[loading]).max() < 0.02 * np.ptp(work[loading])
    # the recorded error is the balance of the recorded channels, from the first loading sample
    from tigrain.engine.energy import CHANNELS, balance_error

    paths = {"kinetic": "/energy/kinetic"} | dict(ENERGY_PATHS)
    ch = {k: run.series(paths[k])[1][loading] for k in CHANNELS}
    np.testing.assert_allclose(balance_error(ch), err[loading], rtol=0,
                               atol=1e-12 * np.ptp(work[loading]))


def test_field_maps(run):
    fields = run.fields()
    assert {"coordination", "solid_fraction"} <= set(fields)
    phi = np.asarray(fields["solid_fraction"].values)
    z = np.asarray(fields["coordination"].values)
    x0, x1, y0, y1 = fields["solid_fraction"].extent
    assert (x0, y0) == (0.0, 0.0) and x1 == pytest.approx(run.scene["container.width"])
    assert phi.shape == z.shape and phi.ndim == 2
    # the bottom rows are packed, the fraction is a fraction
    assert 0.4 < float(np.mean(phi[0])) < 0.95 and np.all((phi >= 0) & (phi <= 1))
    assert 1.0 < float(np.nanmean(z[0])) < 6.0


def test_provenance_of_the_run(run):
    """The run says what made it: this checkout's commit, the backend it ran on."""
    from tigrain.io.provenance import source_commit

    prov = run.provenance
    assert prov["arch"] == "x64" and prov["tigrain_version"] == run.tigrain_version
    assert (prov["git_commit"], prov["git_modified"]) == source_commit()
    assert prov["taichi"].startswith("1.7") and prov["python"].count(".") == 2


def test_the_printed_summary_agrees_with_the_recording(run, tmp_path_factory):
    """``tigrain run``'s closing summary: each line says what the recording holds (the
    scene, the cycles, the final settlement of /cycles/settlement, the code, the file)."""
    from recordings import printed_summary

    text = printed_summary(tmp_path_factory, *SHORT)
    lines = {ln[:17].strip(): ln[17:] for ln in text.splitlines() if len(ln) > 17}
    for key in ("scene", "deposition", "bed height", "solid fraction", "coordination",
                "max overlap", "cycles", "final settlement", "log law", "acceleration",
                "contact loss", "time taken", "code", "recording"):
        assert key in lines, (key, text)
    assert lines["scene"].startswith("quick (seed 7, 40 grains)")
    assert lines["cycles"] == "5"
    n, h = run.cycle_series("/cycles/settlement")
    assert lines["final settlement"].startswith(f"{h[-1] * 1e3:.4g} mm")
    assert lines["recording"] == str(run.path)
    commit = run.provenance["git_commit"]
    assert (f"git {commit[:7]}" if commit else "not a git checkout") in lines["code"]
    loss = lines["contact loss"]
    assert ("negative: a gain" in loss) == loss.startswith("-")


def test_the_drawn_layers_change_no_value_and_are_drawn_again_the_same(run, tmp_path):
    """A real run with ``record.drawn = true`` records every value the same as without it
    (only the scene's key differs), and ``tigrain view``'s drawing of the lean file gives its
    drawn layers bit for bit."""
    from apps.view import write_drawn
    from benchmarks.drawn_layers import differences, drawn_components
    from test_determinism import _equal, recorded_data

    drawn_path = tmp_path / "short_drawn.rrd"  # not in the shared folder: the notebooks read it whole
    make(drawn_path, SHORT[1] + ("--set", "record.drawn=true"))
    full = load_run(drawn_path)
    assert full.scene["record.drawn"] is True and run.scene["record.drawn"] is False
    lean_data, full_data = recorded_data(run), recorded_data(full)
    for key in ("scene", "scene toml"):
        lean_data.pop(key), full_data.pop(key)
    assert lean_data.keys() == full_data.keys()
    for key in lean_data:
        assert _equal(lean_data[key], full_data[key]), key
    assert run.path.stat().st_size < full.path.stat().st_size
    drawn = write_drawn(run.path, tmp_path / "short.drawn.rrd", progress=False)
    assert {entity for entity, _ in drawn_components(drawn)} == {
        "/world/grains", "/world/contacts", "/world/sleeper", "/world/openings"}
    assert differences(drawn, full.path) == []
