"""Property-based checks of the scene schema: any value either builds a valid Scene or raises a
SceneError that names the offending field -- never another exception, never a silent default."""
import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from warp_filament.scene import TOML_KEYS, SceneError, scene_from_dict

FIELDS = [(t, k) for t, keys in TOML_KEYS.items() for k in keys]
values = st.one_of(st.none(), st.booleans(), st.integers(-10**6, 10**6),
                   st.floats(allow_nan=True, allow_infinity=True), st.text(max_size=8),
                   st.lists(st.integers(), max_size=2))


@settings(max_examples=400, deadline=None)
@given(field=st.sampled_from(FIELDS), value=values)
def test_any_value_is_accepted_or_named(field, value):
    table, key = field
    d = {"drive": {"bu": 1.0}}
    if value is None:
        return                                   # TOML has no null
    d.setdefault(table, {})[key] = value
    try:
        s = scene_from_dict(d)
    except SceneError as e:
        assert f"{table}.{key}" in str(e) or (table, key) == ("initial", "noise_variance") and "straight" in str(e) \
            or "steps" in str(e) or "first_step" in str(e), str(e)
        return
    # accepted: the value landed in the scene unchanged (no silent fallback)
    attr = TOML_KEYS[table][key]
    got = getattr(s, attr)
    assert got == value or (isinstance(value, float) and math.isclose(got, value))


@settings(max_examples=200, deadline=None)
@given(table=st.sampled_from(list(TOML_KEYS)), key=st.text(alphabet="abcdefghijklmnopqrstuvwxyz_", min_size=1,
                                                            max_size=12))
def test_unknown_keys_are_rejected(table, key):
    if key in TOML_KEYS[table]:
        return
    with pytest.raises(SceneError, match=f"unknown key {table}.{key}"):
        scene_from_dict({"drive": {"bu": 1.0}, table: {key: 1}})


@settings(max_examples=300, deadline=None)
@given(bu=st.floats(1e-3, 1e5), a=st.floats(0.0, 1.0), c=st.floats(0.0, 1e4), n=st.integers(3, 200),
       gamma=st.floats(0.01, 100.0), times=st.sampled_from([2, 3, 5, 11, 21, 101]))
def test_valid_scenes_build_with_a_consistent_grid(bu, a, c, n, gamma, times):
    s = scene_from_dict({"filament": {"n_segments": n, "gamma": gamma}, "drive": {"bu": bu, "a": a},
                         "clamp": {"c": c}, "output": {"times": times}})
    assert s.n_steps % (times - 1) == 0 and s.n_steps >= (2000 if bu >= 2 else 4000)
    assert s.t_end == pytest.approx(0.9 / bu)
