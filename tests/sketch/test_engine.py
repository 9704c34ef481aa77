"""The registration engine and its parameters (RegistrationParams)."""

import dataclasses

import numpy as np
import pytest

import sketchsoup_nb as ss
from sketchsoup_nb.errors import FormatError, InputError, RegistrationError
from sketchsoup_nb.sketch import DesignSpace, RegistrationParams, SketchSpace, _engine, register
from sketchsoup_nb.sketch._engine import MISSING_IN_OLD_FILES, Engine

#: The keywords of register() and their defaults before RegistrationParams.
OLD_DEFAULTS = {
    "cell": 10.0,
    "eps": 0.02,
    "w_c": 5.0,
    "w_s": 6.0,
    "iterations": 3,
    "appearance_weight": 0.1,
    "outlier_cost": 0.6,
    "distance_weight": 0.5,
    "max_match_distance": 0.1,
    "rgf_sigma_space": 4.0,
    "rgf_sigma_color": 0.05,
    "rgf_iterations": 4,
    "prealign": True,
    "refine": 10,
    "refine_sigmas": [16.0, 8.0, 4.0, 2.0],
    "image_weight": 3000.0,
    "refine_from_identity": True,
    "refine_relax": 30.0,
    "refine_damping": 0.005,
}

#: The options issue 18 added, at their defaults (off: the pipeline as before).
ISSUE_18 = {"flow_start": "none", "refine_from_chain": 0, "refine_matches": True}
QUICK = {"iterations": 1, "refine": 1}


@pytest.fixture(scope="module")
def views():
    return ss.datasets.synthetic_sketches("car", views=4, seed=2, size=96).images


@pytest.fixture(scope="module")
def base(views):
    return register(views[:3], **QUICK)


@pytest.fixture
def refine_calls(monkeypatch):
    """The relax and damping of every refinement the engine runs."""
    calls = []
    real = _engine.refine_dense

    def spy(*args, relax, damping, **kwargs):
        calls.append((relax, damping))
        return real(*args, relax=relax, damping=damping, **kwargs)

    monkeypatch.setattr(_engine, "refine_dense", spy)
    return calls


def _copy(space):
    return Engine.from_space(space).to_space(SketchSpace)


# -- the parameters ---------------------------------------------------------------------------


def test_defaults_are_registers_old_defaults():
    p = RegistrationParams()
    assert p.to_dict() == OLD_DEFAULTS | ISSUE_18
    assert RegistrationParams.names() == tuple(OLD_DEFAULTS | ISSUE_18)


def test_register_documents_every_parameter_with_its_default():
    doc = " ".join(register.__doc__.split())
    for name, value in OLD_DEFAULTS.items():
        value = tuple(value) if isinstance(value, list) else value
        assert f"{name}={value!r}" in doc


def test_params_are_frozen_and_normalised():
    p = RegistrationParams(cell=12, refine_sigmas=[8, 4], prealign=np.bool_(False))
    assert p.cell == 12.0 and isinstance(p.cell, float)
    assert p.refine_sigmas == (8.0, 4.0) and isinstance(p.refine_sigmas, tuple)
    assert p.prealign is False
    with pytest.raises(dataclasses.FrozenInstanceError):
        p.cell = 5.0
    assert RegistrationParams.from_saved(p.to_dict()) == p


@pytest.mark.parametrize(
    ("keywords", "needle"),
    [
        ({"iterations": 21}, "iterations must be between 0 and 20"),
        ({"iterations": 1.5}, "iterations must be an integer"),
        ({"refine": -1}, "refine must be between 0 and 50"),
        ({"eps": 2.0}, "eps must be between"),
        ({"max_match_distance": -0.1}, "max_match_distance"),
        ({"w_c": 0.0}, "w_c must be >="),
        ({"cell": 0.5}, "cell must be between"),
        ({"image_weight": float("nan")}, "image_weight must be finite"),
        ({"outlier_cost": "high"}, "outlier_cost must be a number"),
        ({"refine_relax": 0.0}, "refine_relax must be >="),
        ({"refine_damping": -0.1}, "refine_damping must be >= 0"),
        ({"prealign": "yes"}, "prealign must be True or False"),
        ({"refine_sigmas": 4.0}, "refine_sigmas must be a sequence"),
        ({"refine_sigmas": (4.0, -1.0)}, r"refine_sigmas\[1\]"),
        ({"refine_sigmas": ()}, "refine_sigmas is empty"),
    ],
)
def test_bad_values_name_the_parameter(keywords, needle):
    with pytest.raises(InputError, match=needle):
        RegistrationParams(**keywords)


def test_no_refinement_needs_no_levels():
    assert RegistrationParams(refine=0, refine_sigmas=()).refine_sigmas == ()


def test_unknown_keywords_are_named(views):
    with pytest.raises(InputError, match=r"'refine_relaxx' \(did you mean 'refine_relax'\?\)"):
        register(views[:2], refine_relaxx=3.0)
    with pytest.raises(InputError, match="parameters 'foo', 'bar'; the parameters are cell, eps"):
        register(views[:2], foo=1, bar=2)


def test_register_keeps_the_parameters_it_used(base):
    assert base.params == RegistrationParams(**QUICK)
    sp = register(ss.datasets.synthetic_sketches("lamp", views=2, size=64).images, refine=0)
    assert sp.params.refine == 0 and sp.params.refine_relax == 30.0


# -- seed -------------------------------------------------------------------------------------


def test_there_is_no_registration_seed_and_the_layout_uses_seed_0(views, base):
    """Nothing ever wrote a "seed" parameter: registration has no randomness,
    and the design space's MDS uses DesignSpace's own default seed."""
    assert "seed" not in RegistrationParams.names()
    with pytest.raises(InputError, match="'seed'"):
        register(views[:2], seed=1)
    sp = _copy(base)
    assert sp.design.seed == 0
    np.testing.assert_array_equal(
        sp.design.points, DesignSpace(sp.design_distances(), seed=0).points
    )
    # Registration itself is deterministic.
    again = register(views[:3], **QUICK)
    for i, j in [(0, 1), (2, 0)]:
        np.testing.assert_array_equal(again.warped_vertices(i, j), base.warped_vertices(i, j))


# -- the engine -------------------------------------------------------------------------------


def test_from_space_to_space_is_the_identity(base):
    back = _copy(base)
    assert back.n == base.n and back.names == base.names and back.params == base.params
    assert back.history == base.history
    for i in range(base.n):
        np.testing.assert_array_equal(back.samples[i], base.samples[i])
        np.testing.assert_array_equal(back.is_user[i], base.is_user[i])
        np.testing.assert_array_equal(back.meshes[i].vertices, base.meshes[i].vertices)
        for j in range(base.n):
            if i != j:
                for a, b in zip(back.match_indices(i, j), base.match_indices(i, j), strict=True):
                    np.testing.assert_array_equal(a, b)
                np.testing.assert_array_equal(
                    back.warped_vertices(i, j), base.warped_vertices(i, j)
                )


def test_engine_takes_registration_params():
    with pytest.raises(InputError, match="RegistrationParams"):
        Engine((32, 32), {"eps": 0.02})


def test_add_sketch_uses_the_real_refinement_defaults(base, views, refine_calls):
    """The old engine read refine_relax and refine_damping with defaults 1.0
    and 0.5 that had drifted from register's 30.0 and 0.005."""
    sp = _copy(base)
    sp.add_sketch(views[3])
    assert refine_calls and set(refine_calls) == {(30.0, 0.005)}


def test_add_sketch_uses_the_values_the_space_was_made_with(views, refine_calls):
    sp = register(views[:2], refine_relax=5.0, refine_damping=0.05, **QUICK)
    refine_calls.clear()
    sp.add_sketch(views[2])
    assert refine_calls and set(refine_calls) == {(5.0, 0.05)}


def test_add_sketch_to_an_old_space_uses_what_the_old_reader_used(
    base, views, tmp_path, refine_calls
):
    """A space from before refine_relax and refine_damping existed grows with
    relax 1 and damping 0.5, as it always did (and as it was made)."""
    old = {k: v for k, v in base.params.to_dict().items() if k in OLD_DEFAULTS}
    for key in ("refine_relax", "refine_damping"):
        del old[key]
    path = tmp_path / "old.npz"
    base.save(path)
    _rewrite_params(path, old)
    sp = SketchSpace.load(path)
    assert (sp.params.refine_relax, sp.params.refine_damping) == (1.0, 0.5)
    sp.add_sketch(views[3])
    assert refine_calls and set(refine_calls) == {(1.0, 0.5)}


def test_a_failed_add_sketch_leaves_the_space_as_it_was(base, views):
    sp = _copy(base)
    tiny = np.ones_like(views[0])
    tiny[40, 40] = 0.0
    with pytest.raises(RegistrationError, match="the new sketch 3"):
        sp.add_sketch(tiny)
    assert sp.n == 3 and len(sp.images) == 3 and sp.history == base.history
    np.testing.assert_array_equal(sp.warped_vertices(0, 1), base.warped_vertices(0, 1))


def test_added_sketch_history_and_names(base, views):
    sp = _copy(base)
    new = sp.add_sketch(views[3])
    assert new == 3 and sp.names[3] == "sketch_3" and sp.params == base.params
    assert sp.history[:-1] == base.history
    last = sp.history[-1]
    assert last["added"] == 3 and last["iteration"] == QUICK["iterations"]
    assert set(last) == {"added", "iteration", "replaced", "mean_score", "matched"}
    # The old pairs keep their warps; only pairs with the new sketch were warped.
    np.testing.assert_array_equal(sp.warped_vertices(0, 1), base.warped_vertices(0, 1))


# -- old files --------------------------------------------------------------------------------


def _rewrite_params(path, params):
    """Store ``params`` the way save() has always written them: one JSON dict."""
    import json

    with np.load(path) as z:
        arrays = {k: z[k] for k in z.files}
    arrays["params"] = np.array(json.dumps(params))
    with open(path, "wb") as f:
        np.savez_compressed(f, **arrays)


def test_missing_keys_are_stated():
    assert MISSING_IN_OLD_FILES == {
        "refine_from_identity": True,
        "refine_relax": 1.0,
        "refine_damping": 0.5,
    } | ISSUE_18


def test_a_space_saved_by_the_old_code_loads_with_its_values(base, tmp_path):
    """The old save() wrote json.dumps(params) of register's dict (refine_sigmas
    a list); such a file loads with exactly those values."""
    old = dict(OLD_DEFAULTS, iterations=1, refine=1, refine_relax=7.0, refine_sigmas=[8.0, 2.0])
    path = tmp_path / "old.npz"
    base.save(path)
    _rewrite_params(path, old)
    p = SketchSpace.load(path).params
    assert isinstance(p, RegistrationParams)
    assert p.to_dict() == old | ISSUE_18
    assert p.refine_relax == 7.0 and p.refine_sigmas == (8.0, 2.0)


@pytest.mark.parametrize(
    "dropped",
    [
        ("refine_relax", "refine_damping"),
        ("refine_from_identity", "refine_relax", "refine_damping"),
    ],
)
def test_older_files_take_the_values_the_old_reader_used(base, tmp_path, dropped):
    old = {k: v for k, v in OLD_DEFAULTS.items() if k not in dropped}
    path = tmp_path / "older.npz"
    base.save(path)
    _rewrite_params(path, old)
    p = SketchSpace.load(path).params
    for key in dropped:
        assert getattr(p, key) == MISSING_IN_OLD_FILES[key]
    for key, value in old.items():
        assert p.to_dict()[key] == value


@pytest.mark.parametrize(
    ("change", "needle"),
    [
        ({"eps": None}, "lack eps"),
        ({"seed": 3}, "unknown registration parameter.*seed"),
        ({"iterations": -1}, "iterations must be between"),
    ],
)
def test_damaged_parameters_are_a_format_error(base, tmp_path, change, needle):
    params = dict(OLD_DEFAULTS, **change)
    params = {k: v for k, v in params.items() if v is not None}
    path = tmp_path / "bad.npz"
    base.save(path)
    _rewrite_params(path, params)
    with pytest.raises(FormatError, match=f"bad.npz.*{needle}"):
        SketchSpace.load(path)


# -- user correspondences: the clicks' start and the clicked vertices (issue 14) -----------


@pytest.fixture
def first_levels(monkeypatch):
    """The first_level of every refinement the engine runs."""
    calls = []
    real = _engine.refine_dense

    def spy(*args, first_level=0, **kwargs):
        calls.append(first_level)
        return real(*args, first_level=first_level, **kwargs)

    monkeypatch.setattr(_engine, "refine_dense", spy)
    return calls


def test_without_clicks_the_starts_are_as_before(views, first_levels):
    register(views[:2], **QUICK)
    # Two sketches: the match-warp result and no warp, per ordered pair.
    assert first_levels == [0, 0, 0, 0]


def test_clicks_add_their_smooth_map_as_a_start_past_the_coarsest_level(views, first_levels):
    corr = {(0, 1): [(30, 30, 31, 32), (60, 35, 61, 36), (40, 70, 42, 71), (70, 70, 70, 72)]}
    register(views[:2], corr, **QUICK)
    # Per ordered pair: the match-warp result, no warp, and the clicks' map.
    assert sorted(first_levels) == [0, 0, 0, 0] + [_engine.CLICK_FIRST_LEVEL] * 2


def test_a_click_on_a_stroke_sample_stays_a_vertex_of_the_mesh(views):
    """A click on top of a stroke sample replaces it: two vertices at one
    place would leave one of them out of the triangulation, and the warp
    would ignore that click."""
    samples = ss.sketch.preprocess(views[0]).samples.astype(np.float64)
    on = [samples[k] for k in (3, len(samples) // 2, len(samples) - 4)]
    corr = {(0, 1): [(x, y, x + 1.5, y - 1.0) for x, y in on]}
    space = register(views[:2], corr, **QUICK)
    engine = Engine.from_space(space)
    mesh = engine.meshes[0]
    user = np.arange(engine.n_strokes[0], len(engine.positions[0]))
    assert len(user) == 3
    assert np.isin(user, mesh.triangles).all()
    strokes = engine.positions[0][: engine.n_strokes[0]]
    d = np.hypot(*(strokes[:, None] - np.array(on)[None]).T)
    radius = _engine.USER_REPLACES * engine.params.cell * max(engine.shape) / 500.0
    assert d.min() > radius
    field = space.warp_field(0, 1)
    for x, y, tx, ty in corr[(0, 1)]:
        got = np.array([x, y]) + field[int(round(y)), int(round(x))]
        assert np.hypot(*(got - (tx, ty))) < _engine.CLICK_TOLERANCE


def test_the_clicks_smooth_map_by_their_number():
    from sketchsoup_nb.sketch._warp import fit_points

    rng = np.random.default_rng(1)
    src = rng.uniform(0, 100, (7, 2))
    bend = src + np.c_[3 * np.sin(src[:, 1] / 20), 2 * np.cos(src[:, 0] / 30)]
    pts = rng.uniform(0, 100, (5, 2))
    np.testing.assert_allclose(fit_points(src[:1], src[:1] + 2, pts), pts + 2)
    # Two pairs: the similarity through both.
    turn = np.array([[0.0, -1.0], [1.0, 0.0]])
    np.testing.assert_allclose(fit_points(src[:2], src[:2] @ turn.T, src[:2]), src[:2] @ turn.T)
    # Three or four: affine (exact for an affine map); collinear ones: similarity.
    a = np.array([[1.1, 0.2], [-0.1, 0.9]])
    np.testing.assert_allclose(fit_points(src[:4], src[:4] @ a.T + 5, pts), pts @ a.T + 5)
    line = np.c_[np.arange(3.0), np.arange(3.0)]
    np.testing.assert_allclose(fit_points(line, line + 1, pts), pts + 1)
    # More: a thin-plate spline through every pair.
    np.testing.assert_allclose(fit_points(src, bend, src), bend, atol=1e-6)


# -- which clicks are the same point, and when they contradict (issue 17, item 1) ------------


@pytest.mark.parametrize("offset", [0.0, 1.5])
def test_the_same_click_with_partners_30_px_apart_is_a_contradiction(views, offset):
    corr = {(0, 1): [(30, 30, 40, 40), (30 + offset, 30, 70, 40)]}
    with pytest.raises(InputError, match=r"contradict.*\(40, 40\) and \(70, 40\).*30 px apart"):
        register(views[:2], corr, **QUICK)


def test_the_contradiction_is_found_across_the_two_orders_of_a_pair(views):
    corr = {(0, 1): [(30, 30, 40, 40)], (1, 0): [(70, 40, 30.5, 30)]}
    with pytest.raises(InputError, match="sketch 0 is matched to both"):
        register(views[:2], corr, **QUICK)


def _fixed_pairs(space, i, j):
    """The user matches kept fixed for (i, j), as (x_i, y_i, x_j, y_j) rows."""
    rows, cols = space.fixed_matches(i, j)
    return np.hstack([space.samples[i][rows], space.samples[j][cols]]).round(3).tolist()


def test_close_but_different_points_keep_their_own_partners(views):
    """Two points of the object drawn 4 px apart in sketch 0 (the ground truth's
    case: an edge seen end-on) whose partners lie 30 px apart are two clicks,
    not one contradicting itself."""
    corr = {(0, 1): [(30, 30, 40, 40), (34, 30, 70, 40)]}
    space = register(views[:2], corr, **QUICK)
    assert sorted(_fixed_pairs(space, 0, 1)) == [[30, 30, 40, 40], [34, 30, 70, 40]]
    assert sorted(_fixed_pairs(space, 1, 0)) == [[40, 40, 30, 30], [70, 40, 34, 30]]


def test_a_repeated_click_is_kept_once(views):
    corr = {(0, 1): [(30, 30, 40, 40), (30, 30, 43, 41)], (1, 0): [(40, 40, 30, 30)]}
    space = register(views[:2], corr, **QUICK)
    assert _fixed_pairs(space, 0, 1) == [[30, 30, 40, 40]]
    assert _fixed_pairs(space, 1, 0) == [[40, 40, 30, 30]]


def test_transitivity_joins_the_same_click_and_never_points_10_px_apart(views):
    """Sketch 0's click at (30, 30) for sketch 1 and at (31.5, 30) for sketch 2 is
    one point (within SAME_CLICK): its partners are matched to each other. Its
    clicks at (60, 35) and (70, 35) are two points: no match between (61, 36)
    and (71, 37)."""
    assert _engine.SAME_CLICK < 10
    corr = {
        (0, 1): [(30, 30, 31, 32), (60, 35, 61, 36)],
        (0, 2): [(31.5, 30, 33, 31), (70, 35, 71, 37)],
    }
    space = register(views[:3], corr, **QUICK)
    assert _fixed_pairs(space, 1, 2) == [[31, 32, 33, 31]]
    assert _fixed_pairs(space, 2, 1) == [[33, 31, 31, 32]]
