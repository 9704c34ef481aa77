"""The synthetic silhouette collections: determinism, ground truth, smoothness, saving."""

import csv

import cv2
import numpy as np
import pytest

from sketchsoup_nb.datasets import (
    SILHOUETTE_FAMILIES,
    SyntheticSilhouettes,
    _silhouettes,
    synthetic_silhouettes,
)
from sketchsoup_nb.errors import InputError

N_PARAMS = {"leaf": 4, "bottle": 4, "fish": 3}


def iou(a, b):
    return (a & b).sum() / (a | b).sum()


def centroid(mask):
    rows, cols = np.nonzero(mask)
    return np.array([cols.mean(), rows.mean()])


@pytest.mark.parametrize("family", SILHOUETTE_FAMILIES)
def test_same_seed_is_bit_identical_and_another_seed_differs(family):
    kwargs = dict(n=6, family=family, size=64, background="textured", reflect=True)
    a, b = synthetic_silhouettes(seed=3, **kwargs), synthetic_silhouettes(seed=3, **kwargs)
    other = synthetic_silhouettes(seed=4, **kwargs)
    assert all(np.array_equal(x, y) for x, y in zip(a.images, b.images, strict=True))
    assert all(np.array_equal(x, y) for x, y in zip(a.masks, b.masks, strict=True))
    assert np.array_equal(a.params, b.params) and np.array_equal(a.transforms, b.transforms)
    assert a.names == b.names and a.seed == 3
    assert not np.array_equal(a.params, other.params)
    assert not any(np.array_equal(x, y) for x, y in zip(a.images, other.images, strict=True))


def test_switching_appearance_or_placement_keeps_the_shapes():
    base = synthetic_silhouettes(5, "leaf", seed=9, size=48)
    for kwargs in (dict(colour=False), dict(background="alpha"), dict(transform=False)):
        assert np.array_equal(
            synthetic_silhouettes(5, "leaf", seed=9, size=48, **kwargs).params, base.params
        )
    plain = synthetic_silhouettes(5, "leaf", seed=9, size=48, colour=False)
    assert all(np.array_equal(x, y) for x, y in zip(base.masks, plain.masks, strict=True))


@pytest.mark.parametrize("family", SILHOUETTE_FAMILIES)
@pytest.mark.parametrize("background", ["white", "textured", "alpha"])
def test_types_shapes_and_ranges(family, background):
    n, size = 5, 40
    coll = synthetic_silhouettes(n, family, seed=1, size=size, background=background)
    assert isinstance(coll, SyntheticSilhouettes) and len(coll) == n
    assert coll.family == family and len(coll.param_names) == N_PARAMS[family]
    channels = 4 if background == "alpha" else 3
    for image, mask in zip(coll.images, coll.masks, strict=True):
        assert image.dtype == np.uint8 and image.shape == (size, size, channels)
        assert mask.dtype == bool and mask.shape == (size, size) and mask.any()
    assert coll.params.dtype == np.float64 and coll.params.shape == (n, N_PARAMS[family])
    assert ((coll.params >= 0) & (coll.params <= 1)).all()
    assert coll.transforms.dtype == np.float64 and coll.transforms.shape == (n, 2, 3)
    assert coll.names == sorted(coll.names) == [f"{family}_{i:04d}" for i in range(n)]


@pytest.mark.parametrize("family", SILHOUETTE_FAMILIES)
def test_white_background_thresholds_back_to_the_mask(family):
    coll = synthetic_silhouettes(12, family, seed=2, size=96, reflect=True)
    for image, mask in zip(coll.images, coll.masks, strict=True):
        near_white = (image > 245).all(axis=2)
        assert not (near_white & mask).any()
        assert image[mask].max() <= 235
        # Outside the mask only the anti-aliased rim may be non-white.
        rim = cv2.dilate(mask.astype(np.uint8), np.ones((5, 5), np.uint8)).astype(bool)
        assert (near_white | rim).all()
        assert (image[~rim] == 255).all()


def test_black_objects_and_alpha_images():
    black = synthetic_silhouettes(4, "fish", seed=5, size=64, colour=False)
    for image, mask in zip(black.images, black.masks, strict=True):
        core = cv2.erode(mask.astype(np.uint8), np.ones((3, 3), np.uint8)).astype(bool)
        assert (image[core] == 0).all()
    alpha = synthetic_silhouettes(4, "fish", seed=5, size=64, background="alpha")
    white = synthetic_silhouettes(4, "fish", seed=5, size=64)
    for image, mask, plain in zip(alpha.images, alpha.masks, white.images, strict=True):
        assert np.array_equal(image[..., 3], mask * np.uint8(255))
        assert (image[~mask][:, :3] == 255).all()
        assert image[mask][:, :3].max() <= 212
        core = cv2.erode(mask.astype(np.uint8), np.ones((3, 3), np.uint8)).astype(bool)
        assert np.array_equal(image[core][:, :3], plain[core])


def test_textured_background_defeats_a_white_threshold():
    coll = synthetic_silhouettes(4, "bottle", seed=6, size=64, background="textured")
    for image, mask in zip(coll.images, coll.masks, strict=True):
        foreground_by_threshold = ~(image > 245).all(axis=2)
        assert (foreground_by_threshold & ~mask).mean() > 0.5


@pytest.mark.parametrize("size", [32, 100])
@pytest.mark.parametrize("family", SILHOUETTE_FAMILIES)
def test_objects_keep_off_the_border(family, size):
    coll = synthetic_silhouettes(25, family, seed=7, size=size, reflect=True)
    margin = max(4, size // 64)
    frame = np.ones((size, size), bool)
    frame[margin:-margin, margin:-margin] = False
    for image, mask in zip(coll.images, coll.masks, strict=True):
        assert not (mask & frame).any()
        assert (image[frame] == 255).all()


@pytest.mark.parametrize("family", SILHOUETTE_FAMILIES)
def test_recorded_transform_maps_the_canonical_shape(family):
    kwargs = dict(n=20, family=family, seed=8, size=128, colour=False)
    moved = synthetic_silhouettes(reflect=True, **kwargs)
    canonical = synthetic_silhouettes(transform=False, **kwargs)
    assert np.array_equal(canonical.transforms, np.broadcast_to(np.eye(2, 3), (20, 2, 3)))
    determinants = []
    for matrix, mask, upright in zip(moved.transforms, moved.masks, canonical.masks, strict=True):
        linear = matrix[:, :2]
        scale = np.sqrt(abs(np.linalg.det(linear)))
        # A similarity: orthogonal up to one uniform scale.
        np.testing.assert_allclose(linear.T @ linear, scale**2 * np.eye(2), atol=1e-12)
        assert 0.75 - 1e-9 <= scale <= 1.0 + 1e-9
        rotation = linear / scale @ np.diag([np.sign(np.linalg.det(linear)), 1.0])
        assert abs(np.degrees(np.arctan2(rotation[1, 0], rotation[0, 0]))) <= 30.0 + 1e-9
        expected = linear @ centroid(upright) + matrix[:, 2]
        assert np.linalg.norm(centroid(mask) - expected) < 1.5
        assert mask.sum() / upright.sum() == pytest.approx(scale**2, rel=0.03)
        determinants.append(np.linalg.det(linear))
    assert min(determinants) < 0 < max(determinants)


def test_reflect_without_transform_only_mirrors():
    coll = synthetic_silhouettes(10, "fish", seed=3, size=64, transform=False, reflect=True)
    upright = synthetic_silhouettes(10, "fish", seed=3, size=64, transform=False)
    mirrored = coll.transforms[:, 0, 0] < 0
    assert 0 < mirrored.sum() < 10
    for flip, mask, plain in zip(mirrored, coll.masks, upright.masks, strict=True):
        # Equal up to how the rasteriser rounds mirrored edges.
        assert iou(mask, plain[:, ::-1] if flip else plain) > 0.98
        assert iou(mask, plain[:, ::-1] if not flip else plain) < 0.98


@pytest.mark.parametrize("family", SILHOUETTE_FAMILIES)
def test_dims_fixes_the_other_parameters(family):
    coll = synthetic_silhouettes(30, family, seed=4, size=32, dims=2, colour=False)
    assert (coll.params[:, 2:] == 0.5).all()
    assert np.unique(coll.params[:, :2], axis=0).shape[0] == 30


def test_one_dimension_is_evenly_spread_with_both_extremes_and_shuffled():
    coll = synthetic_silhouettes(41, "leaf", seed=5, size=32, dims=1, colour=False)
    values = coll.params[:, 0]
    gaps = np.diff(np.sort(values)) * 40
    assert values.min() == 0.0 and values.max() == 1.0
    assert ((gaps > 0.45) & (gaps < 1.55)).all()
    assert not (np.diff(values) > 0).all()
    assert synthetic_silhouettes(1, "leaf", size=32, dims=1).params[0, 0] == 0.5


@pytest.mark.parametrize("family", SILHOUETTE_FAMILIES)
def test_shapes_change_smoothly_along_the_first_parameter(family):
    coll = synthetic_silhouettes(
        32, family, seed=6, size=96, dims=1, transform=False, colour=False
    )
    masks = [coll.masks[i] for i in np.argsort(coll.params[:, 0])]
    for i in range(len(masks) - 1):
        assert iou(masks[i], masks[i + 1]) > 0.85
    # Further along the parameter, less alike, from every starting image.
    for i in range(len(masks)):
        ahead = [iou(masks[i], m) for m in masks[i:]]
        assert (np.diff(ahead) < 0.003).all()


@pytest.mark.parametrize("family", SILHOUETTE_FAMILIES)
def test_every_parameter_changes_the_outline_smoothly_and_monotonically(family):
    size, d = 96, N_PARAMS[family]
    canvas = _silhouettes._Canvas(size)
    for j in range(d):
        masks = []
        for value in np.linspace(0.0, 1.0, 21):
            p = np.full(d, 0.5)
            p[j] = value
            outline = _silhouettes._GEOMETRY[family](p).outline
            placement = _silhouettes._Placement.fit(outline, size, 4)
            masks.append(_silhouettes._coverage(canvas, placement.points(outline)) >= 0.5)
        steps = [iou(a, b) for a, b in zip(masks, masks[1:], strict=False)]
        assert min(steps) > 0.85, (family, j)
        assert iou(masks[0], masks[-1]) < 0.92, (family, j)
        for i in range(len(masks)):
            ahead = [iou(masks[i], m) for m in masks[i:]]
            assert (np.diff(ahead) < 0.005).all(), (family, j, i)


def test_colour_follows_the_parameter():
    coll = synthetic_silhouettes(24, "fish", seed=2, size=64, dims=1, transform=False)
    warmth = [
        image[mask][:, 0].mean() - image[mask][:, 2].mean()
        for image, mask in zip(coll.images, coll.masks, strict=True)
    ]
    ranks = np.argsort(np.argsort(coll.params[:, 0])), np.argsort(np.argsort(warmth))
    assert np.corrcoef(*ranks)[0, 1] > 0.9


@pytest.mark.parametrize("background", ["white", "alpha"])
def test_save_writes_what_cv2_reads_back(tmp_path, background):
    coll = synthetic_silhouettes(3, "bottle", seed=1, size=48, background=background)
    folder = tmp_path / "new" / "coll"
    paths = coll.save(folder)
    assert [p.name for p in paths] == [f"{name}.png" for name in coll.names] + ["params.csv"]
    code = cv2.COLOR_BGRA2RGBA if background == "alpha" else cv2.COLOR_BGR2RGB
    for path, image in zip(paths, coll.images, strict=False):
        assert np.array_equal(
            cv2.cvtColor(cv2.imread(str(path), cv2.IMREAD_UNCHANGED), code), image
        )
    with open(paths[-1], newline="", encoding="utf-8") as handle:
        rows = list(csv.reader(handle))
    matrix = [f"m{r}{c}" for r in range(2) for c in range(3)]
    assert rows[0] == ["name", *coll.param_names, *matrix]
    assert [row[0] for row in rows[1:]] == coll.names
    table = np.array([[float(v) for v in row[1:]] for row in rows[1:]])
    assert np.array_equal(table[:, :4], coll.params)
    assert np.array_equal(table[:, 4:].reshape(-1, 2, 3), coll.transforms)


@pytest.mark.parametrize(
    ("kwargs", "argument"),
    [
        (dict(n=0), "n"),
        (dict(n=100_001), "n"),
        (dict(n=2.0), "n"),
        (dict(n=True), "n"),
        (dict(family="cat"), "family"),
        (dict(family=None), "family"),
        (dict(seed=-1), "seed"),
        (dict(seed=0.5), "seed"),
        (dict(size=31), "size"),
        (dict(size=4097), "size"),
        (dict(dims=0), "dims"),
        (dict(dims=5), "dims"),
        (dict(family="fish", dims=4), "dims"),
        (dict(background="black"), "background"),
        (dict(transform="yes"), "transform"),
        (dict(reflect=None), "reflect"),
        (dict(colour=1), "colour"),
    ],
)
def test_bad_arguments_name_the_argument(kwargs, argument):
    with pytest.raises(InputError, match=rf"^{argument} must be") as info:
        synthetic_silhouettes(**{"n": 2, "size": 32, **kwargs})
    assert isinstance(info.value, ValueError)


def test_repr_is_short():
    text = repr(synthetic_silhouettes(2, "leaf", size=32))
    assert text.startswith("SyntheticSilhouettes(family='leaf', n=2") and len(text) < 200


def test_values_extremes_and_kendall_tau_read_the_hidden_parameters():
    coll = synthetic_silhouettes(12, "bottle", size=32, dims=2)
    for param in (0, 1, "neck", "shoulder"):
        column = coll.param_names.index(param) if isinstance(param, str) else param
        values = coll.values(param)
        assert list(values) == coll.names
        assert list(values.values()) == coll.params[:, column].tolist()
        lo, hi = coll.extremes(param)
        assert values[lo] == min(values.values()) and values[hi] == max(values.values())
        ordered = sorted(coll.names, key=values.get)
        assert coll.kendall_tau(ordered, param) == pytest.approx(1.0)
        assert coll.kendall_tau(ordered[::-1], param) == pytest.approx(-1.0)
    swapped = sorted(coll.names, key=coll.values().get)
    swapped[0], swapped[-1] = swapped[-1], swapped[0]
    assert -1.0 < coll.kendall_tau(swapped) < 1.0
    with pytest.raises(InputError, match="'nope'"):
        coll.kendall_tau([coll.names[0], "nope"])
    with pytest.raises(InputError, match="at least two"):
        coll.kendall_tau(coll.names[:1])
    with pytest.raises(InputError, match="param must be"):
        coll.values("fork")
    with pytest.raises(InputError, match="param must be between"):
        coll.extremes(4)
