"""Scene validation: every refusal names the key, the value and what is allowed.

Files, ``--set`` style overrides (``load_scene(None, ["key=value"])``) and dict overrides
go through the same checks; the resolved TOML reads back to an equal Scene.
"""

import math
import re

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from tigrain.errors import SceneError
from tigrain.scene import critical_time_step, load_scene, scene_to_toml


def refused(overrides, key, value_text, allowed):
    """Assert load_scene(None, overrides) raises SceneError naming key, value and rule."""
    pattern = (re.escape(f"scene key '{key}' = ") + ".*" + re.escape(value_text) + ".*"
               + re.escape(allowed))
    with pytest.raises(SceneError, match=pattern) as info:
        load_scene(None, overrides)
    assert info.value.key == key
    return info.value


def refused_file(tmp_path, text, key, allowed):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(SceneError, match=re.escape(f"scene key '{key}'") + ".*"
                       + re.escape(allowed)) as info:
        load_scene(path)
    assert info.value.key == key


def test_defaults_load_and_are_valid():
    sc = load_scene(None)
    assert sc.solver.dt <= sc.solver.dt_safety * critical_time_step(sc)
    assert sc.k_n == pytest.approx(sc.contact.E * sc.container.thickness
                                   / (sc.contact.c_n * (1 - sc.contact.nu ** 2)), rel=1e-15)


# -- unknown keys ---------------------------------------------------------------------

def test_unknown_top_level_key(tmp_path):
    refused_file(tmp_path, 'colour = "red"\n', "colour", "unknown key; allowed: name, seed")
    refused(["colour=red"], "colour", "'red'", "unknown key")
    refused_file(tmp_path, "[granes]\ncount = 3\n", "granes", "unknown key")
    refused(["granes.count=3"], "granes.count", "3", "unknown key; sections: grains")


def test_unknown_key_in_a_section(tmp_path):
    refused_file(tmp_path, "[grains]\ncolour = 1\n", "grains.colour",
                 "unknown key; allowed: count, r_min")
    refused(["contact.mu_static=0.5"], "contact.mu_static", "0.5",
            "unknown key; allowed: E, nu, mu")
    refused(["grains.count.x=1"], "grains.count.x", "1", "unknown key")


# -- types ----------------------------------------------------------------------------

@pytest.mark.parametrize("override, key, value, allowed", [
    ("grains.count=many", "grains.count", "'many'", "must be an integer"),
    ("grains.count=2.5", "grains.count", "2.5", "must be an integer"),
    ("contact.E=big", "contact.E", "'big'", "must be a number"),
    ("contact.E=true", "contact.E", "True", "must be a number"),
    ("sleeper.enabled=1", "sleeper.enabled", "1", "must be true or false"),
    ("contact.sliding=3", "contact.sliding", "3", "must be a string"),
    ("contact.sliding=sticky", "contact.sliding", "'sticky'", "must be one of 'paper', 'capped'"),
    ("grains.r2_ratio=[0.5]", "grains.r2_ratio", "[0.5]", "must be a list of 2 numbers"),
    ("contact.mu=nan", "contact.mu", "nan", "must be finite"),
    ("load.dF=inf", "load.dF", "inf", "must be finite"),
])
def test_wrong_type(override, key, value, allowed):
    refused([override], key, value, allowed)


def test_section_that_is_not_a_table(tmp_path):
    refused_file(tmp_path, "grains = 3\n", "grains", "must be a table")


# -- ranges ---------------------------------------------------------------------------

@pytest.mark.parametrize("key", ["grains.density", "contact.c_n", "contact.c_t", "contact.E",
                                 "sleeper.mass", "solver.dt", "container.thickness",
                                 "load.frequency", "grains.r_min"])
@pytest.mark.parametrize("value", [0, -1.0])
def test_non_positive_is_refused(key, value):
    refused([f"{key}={value}"], key, repr(float(value)), "must be > 0")


def test_r_min_above_r_max():
    refused(["grains.r_min=0.006", "grains.r_max=0.005"], "grains.r_min", "0.006",
            "must be <= grains.r_max = 0.005")
    assert load_scene(None, ["grains.r_min=0.005", "grains.r_max=0.005"]).grains.r_min == 0.005


@pytest.mark.parametrize("ratio, allowed", [
    ("[0.0, 0.5]", "each bound must be in (0, 1]"),
    ("[0.5, 1.2]", "each bound must be in (0, 1]"),
    ("[-0.1, 0.5]", "each bound must be in (0, 1]"),
    ("[0.8, 0.5]", "lower bound must be <= upper"),
])
def test_r2_ratio_outside_the_unit_interval(ratio, allowed):
    refused([f"grains.r2_ratio={ratio}"], "grains.r2_ratio", "", allowed)


def test_r2_ratio_bounds_included():
    assert load_scene(None, ["grains.r2_ratio=[1.0, 1.0]"]).grains.r2_ratio == (1.0, 1.0)


@pytest.mark.parametrize("key", ["contact.mu", "contact.mu_wall", "contact.alpha_n",
                                 "contact.alpha_t", "load.F0", "load.dF"])
def test_negative_friction_damping_and_load(key):
    refused([f"{key}=-0.1"], key, "-0.1", "must be >= 0")
    load_scene(None, [f"{key}=0"])  # zero is allowed


def test_time_step_above_the_stability_limit():
    sc = load_scene(None)
    limit = sc.solver.dt_safety * critical_time_step(sc)
    assert load_scene(None, [f"solver.dt={0.99 * limit!r}"]).solver.dt == 0.99 * limit
    err = refused([f"solver.dt={1.01 * limit!r}"], "solver.dt", repr(1.01 * limit),
                  "above the stability limit")
    assert f"{limit:.3g}" in str(err)
    # a stiffer contact (4 x E) lowers the limit by 2; a denser grain (4 x rho) raises it by 2
    stiff = load_scene(None, [f"contact.E={4 * sc.contact.E!r}", f"solver.dt={0.4 * limit!r}"])
    assert critical_time_step(stiff) == pytest.approx(critical_time_step(sc) / 2, rel=1e-12)
    refused([f"contact.E={4 * sc.contact.E!r}", f"solver.dt={0.6 * limit!r}"], "solver.dt",
            "", "above the stability limit")
    dense = load_scene(None, [f"grains.density={4 * sc.grains.density!r}",
                              f"solver.dt={1.9 * limit!r}"])
    assert critical_time_step(dense) == pytest.approx(2 * critical_time_step(sc), rel=1e-12)


def test_critical_step_of_an_undamped_contact_closed_form():
    """Without damping the limit is 2 / w, w = sqrt(k / m_eff), for the lightest grain.

    The thinnest hexagon (r2 = rho r1) has I / m = (5/24) (r1^2 + r2^2) (the regular
    hexagon's 5/12 R^2 under the affine map), and a contact at the vertex r1 has
    m_eff = m / (1 + m r1^2 / I) = m / (1 + 24 / (5 (1 + rho^2))).
    """
    from tigrain.physics.shapes import ellipse_hexagon, polygon_properties

    sc = load_scene(None, ["contact.alpha_n=0", "contact.alpha_t=0"])
    g = sc.grains
    rho = g.r2_ratio[0]
    area = polygon_properties(ellipse_hexagon(g.r_min, rho * g.r_min, 0.0))[0]
    assert area == pytest.approx(1.5 * math.sqrt(3) * rho * g.r_min ** 2, rel=1e-14)
    m = g.density * area * sc.container.thickness
    m_eff = m / (1 + 24 / (5 * (1 + rho ** 2)))
    expected = 2.0 / math.sqrt(max(sc.k_n, sc.k_t) / m_eff)
    assert critical_time_step(sc) == pytest.approx(expected, rel=1e-12)


def test_container_too_narrow():
    sc = load_scene(None)
    w = 4 * sc.grains.r_max
    refused([f"container.width={0.99 * w!r}"], "container.width", repr(0.99 * w),
            f"too narrow for grains of r_max = {sc.grains.r_max}")
    assert load_scene(None, [f"container.width={w!r}"]).container.width == w


def test_sleeper_wider_than_the_container():
    refused(["sleeper.width_fraction=1.5"], "sleeper.width_fraction", "1.5", "(0, 1]")
    refused(["sleeper.width_fraction=0"], "sleeper.width_fraction", "0", "(0, 1]")
    assert load_scene(None, ["sleeper.width_fraction=1.0"]).sleeper_width == pytest.approx(
        load_scene(None).container.width)


def test_name_seed_and_permanent_age():
    refused(["name=a/b"], "name", "'a/b'", "without slashes")
    refused(["seed=-1"], "seed", "-1", "integer >= 0")
    refused(["record.permanent_age=forever"], "record.permanent_age", "'forever'",
            "period(s)")
    sc = load_scene(None, ["record.permanent_age='2 periods'", "load.frequency=20"])
    assert sc.permanent_age_s == pytest.approx(0.1)


# -- overrides ------------------------------------------------------------------------

def test_set_style_overrides(tmp_path):
    sc = load_scene(None, ["load.dF=1000"])
    assert sc.load.dF == 1000.0 and isinstance(sc.load.dF, float)
    refused(["load.dF=-1000"], "load.dF", "-1000", "must be >= 0")
    refused(["load.dF=lots"], "load.dF", "'lots'", "must be a number")
    with pytest.raises(SceneError, match=re.escape("override 'load.dF' has no '=': write it "
                                                   "key=value, e.g. load.dF=1000")) as info:
        load_scene(None, ["load.dF"])  # one line naming the override, no "= None"
    assert info.value.key == "load.dF" and "None" not in str(info.value)
    # on top of a file, the override wins and is checked the same way
    path = tmp_path / "s.toml"
    path.write_text("name = 'base'\n[load]\ndF = 500.0\n")
    assert load_scene(path).load.dF == 500.0
    assert load_scene(path, ["load.dF=1500"]).load.dF == 1500.0
    with pytest.raises(SceneError, match="load.dF"):
        load_scene(path, ["load.dF=-1"])
    # dict overrides too
    assert load_scene(None, {"contact.mu": 0.3}).contact.mu == 0.3


def test_round_trip_through_toml(tmp_path):
    scenes = [
        load_scene(None),
        load_scene(None, ["name=trip", "seed=42", "grains.count=33", "grains.r_max=0.01",
                          "grains.r2_ratio=[0.3, 0.6]", "contact.sliding=capped",
                          "contact.mu=0.45", "sleeper.width_fraction=1.0",
                          "sleeper.enabled=false", "load.frequency=40",
                          "record.permanent_age='3 periods'", "solver.integrator=verlet"]),
    ]
    for sc in scenes:
        path = tmp_path / f"{sc.name}.toml"
        path.write_text(scene_to_toml(sc))
        back = load_scene(path)
        assert back == sc
        assert scene_to_toml(back) == scene_to_toml(sc)


def test_missing_or_broken_file(tmp_path):
    with pytest.raises(SceneError, match="not found"):
        load_scene(tmp_path / "nothing.toml")
    bad = tmp_path / "broken.toml"
    bad.write_text("[grains\ncount = 3\n")
    with pytest.raises(SceneError, match="not valid TOML"):
        load_scene(bad)


# -- property: random bad values of numeric keys ---------------------------------------

POSITIVE = ["grains.density", "grains.r_min", "grains.r_max", "contact.E", "contact.c_n",
            "contact.c_t", "sleeper.mass", "solver.dt", "load.frequency",
            "container.thickness", "container.width"]
NON_NEGATIVE = ["contact.mu", "contact.mu_wall", "contact.alpha_n", "contact.alpha_t",
                "load.F0", "load.dF"]
POSITIVE_INT = ["grains.count", "record.samples_per_cycle"]

not_a_number = st.one_of(st.text(max_size=5), st.booleans(), st.none(),
                         st.lists(st.floats(), max_size=2))
non_finite = st.sampled_from([math.inf, -math.inf, math.nan])


# Subnormal floats are left out: once a Taichi kernel has run, the process flushes
# subnormal results to zero (the CPU's flush-to-zero mode), so -5e-324 can come out as
# -0.0 (allowed for a non-negative key) depending on which tests ran before.
def bad_values(key):
    if key in POSITIVE:
        return st.one_of(st.floats(max_value=0.0, allow_subnormal=False), non_finite,
                         not_a_number)
    if key in NON_NEGATIVE:
        return st.one_of(st.floats(max_value=-1e-300, allow_subnormal=False), non_finite,
                         not_a_number)
    return st.one_of(st.integers(max_value=0),
                     st.floats(allow_nan=True, allow_subnormal=False).filter(
                         lambda v: not (math.isfinite(v) and v.is_integer() and v > 0)),
                     not_a_number)


@st.composite
def key_and_bad_value(draw):
    key = draw(st.sampled_from(POSITIVE + NON_NEGATIVE + POSITIVE_INT))
    return key, draw(bad_values(key))


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(key_and_bad_value())
def test_every_bad_numeric_value_is_refused_naming_its_key(case):
    key, value = case
    with pytest.raises(SceneError) as info:
        load_scene(None, {key: value})
    assert info.value.key == key
    assert key in str(info.value)


@pytest.mark.parametrize("overrides", [
    ["grains.r_min=1e-200", "grains.r_max=1e-200"],
    ["grains.r_min=1e-200"],
])
def test_extreme_positive_values_raise_scene_error_or_load(overrides):
    try:
        load_scene(None, overrides)
    except SceneError:
        pass


def test_an_unknown_schedule_is_refused_not_ignored():
    """``solver.schedule`` names one of the built schedules; anything else is refused with
    its key, not silently run as another."""
    refused(["solver.schedule=gpu"], "solver.schedule", "'gpu'", "must be one of")
    for name in ("scene", "grain", "auto"):
        assert load_scene(None, [f"solver.schedule={name}"]).solver.schedule == name


def test_the_key_reference_in_docs_is_current_and_lists_every_key():
    """docs/scene-keys.md is what the scene's definitions give (regenerate it with
    ``python -m tigrain.scene > docs/scene-keys.md``), and names every key with its
    default and the validator's sentence of what is allowed."""
    from pathlib import Path

    from tigrain.scene import key_reference, load_scene, scene_to_flat

    text = key_reference()
    assert (Path(__file__).parents[1] / "docs" / "scene-keys.md").read_text() == text
    for key in scene_to_flat(load_scene(None)):
        if "." in key:
            section, name = key.split(".")
            block = text.split(f"## `[{section}]`")[1].split("## ")[0]
            assert f"| `{name}` |" in block, key
    assert "| `dt` | `2e-06` | > 0 |" in text
    assert "| `integrator` | `\"verlet\"` | one of 'gear', 'verlet' | yes |" in text
