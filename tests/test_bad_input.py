"""Bad input, as users make it: random scene files and ``--set`` values.

Property (hypothesis): a scene document mixing valid keys, mistyped keys, unknown sections
and values of every TOML type either loads or is refused with a ``SceneError`` that names
one key, the key's value and what is allowed; no other exception escapes. On the command
line a refused scene is exit status 2, a message naming the key, and no output file.
"""

import math
import subprocess
import sys

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from tigrain.errors import SceneError
from tigrain.scene import load_scene, scene_to_flat

DEFAULTS = scene_to_flat(load_scene(None))
KNOWN = sorted(k for k in DEFAULTS if "." in k)
SECTIONS = sorted({k.split(".")[0] for k in KNOWN})

scalar = st.one_of(
    st.integers(min_value=-10**6, max_value=10**6),
    st.floats(allow_nan=True, allow_infinity=True, allow_subnormal=False, width=64),
    st.booleans(),
    st.text(alphabet="abcxyz_ -.0123", max_size=8),
)
value = st.one_of(scalar, st.lists(scalar, max_size=3))
word = st.text(alphabet="abcdefghijklmnopqrstuvwxyz_", min_size=1, max_size=10)


def toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    return "[" + ", ".join(toml_value(x) for x in v) + "]"


@st.composite
def scene_documents(draw):
    """(TOML text, dotted keys it sets): known keys with random values, some unknown."""
    entries = {}
    for _ in range(draw(st.integers(1, 6))):
        if draw(st.booleans()):
            key = draw(st.sampled_from(KNOWN))
            # half the time a value of the default's type, else anything
            v = DEFAULTS[key]
            if draw(st.booleans()) and isinstance(v, float) and not isinstance(v, bool):
                v = draw(st.floats(allow_nan=True, allow_subnormal=False))
            elif draw(st.booleans()):
                v = draw(value)
        else:
            section = draw(st.one_of(st.sampled_from(SECTIONS), word))
            key = f"{section}.{draw(word)}"
            v = draw(value)
        entries[key] = v
    lines = []
    for section in sorted({k.split(".")[0] for k in entries}):
        lines.append(f"[{section}]")
        for key, v in entries.items():
            if key.split(".")[0] == section:
                lines.append(f"{key.split('.', 1)[1]} = {toml_value(v)}")
    return "\n".join(lines) + "\n", set(entries)


@settings(max_examples=300, deadline=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
@given(scene_documents())
def test_random_scene_files_load_or_name_a_key(tmp_path, doc):
    text, keys = doc
    path = tmp_path / "random.toml"
    path.write_text(text)
    try:
        load_scene(path)
    except SceneError as exc:
        # the key at fault is one the document set, or a key whose allowed range the
        # document's values moved (a cross-key check), or a section it misnamed
        sections = {k.split(".")[0] for k in keys}
        assert exc.key in keys or exc.key in DEFAULTS or exc.key in sections, (exc.key, text)
        assert exc.key in str(exc) and exc.allowed


@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.sampled_from(KNOWN), value)
def test_random_set_values_load_or_name_their_key(key, v):
    try:
        load_scene(None, [f"{key}={toml_value(v)}"])
    except SceneError as exc:
        assert exc.key == key or exc.key in DEFAULTS, (exc.key, key, v)
        assert exc.key in str(exc)


@pytest.mark.parametrize("override, key", [
    # values each key's own range admits, whose products leave the range of floats: the
    # first two were found by the property above (a ZeroDivisionError in the stability
    # limit's computation)
    ("grains.density=2.2250738585072014e-308", "grains.density"),
    ("contact.E=2.2250738585072014e-308", "contact.E"),
    ("grains.density=1e-300", "grains.density"),
    ("contact.c_t=1e-300", "contact.c_t"),
    ("container.thickness=1e300", "container.thickness"),
])
def test_products_out_of_the_float_range_name_their_key(override, key):
    with pytest.raises(SceneError) as exc:
        load_scene(None, [override])
    assert exc.value.key == key and "range of double-precision numbers" in str(exc.value)


@pytest.mark.parametrize("args, key", [
    (["--set", "grains.count=-3"], "grains.count"),
    (["--set", "contact.muu=0.3"], "contact.muu"),
    (["--set", "solver.dt=1e-3"], "solver.dt"),
    (["--set", "grains.r_min=0.02"], "grains.r_min"),
])
def test_run_refuses_bad_input_before_writing_anything(tmp_path, args, key):
    out = tmp_path / "out.rrd"
    proc = subprocess.run([sys.executable, "-m", "apps.cli", "run", "assets/scenes/quick.toml",
                           *args, "-o", str(out), "--no-progress"],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2, proc.stderr
    assert key in proc.stderr
    assert "Traceback" not in proc.stderr
    assert list(tmp_path.iterdir()) == []
