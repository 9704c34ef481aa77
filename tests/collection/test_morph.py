"""Data-driven morphs through a sequence (paper section 7.1)."""

import types

import numpy as np
import pytest

import sketchsoup_nb.datasets as datasets
from sketchsoup_nb.collection._appearance import to_lab
from sketchsoup_nb.collection._morph import (
    PairMesh,
    _edges,
    fold_over_fraction,
    image_layer,
    pair_mesh,
    render,
    texture_anchors,
)
from sketchsoup_nb.collection._sequence import Sequence
from sketchsoup_nb.errors import InputError

_CACHE = {}


def _sequence():
    if "seq" not in _CACHE:
        data = datasets.synthetic_silhouettes(4, "bottle", seed=8, size=112, dims=1)
        _CACHE["seq"] = Sequence.from_images(data.images, M=60).align()
    return _CACHE["seq"]


def test_n_step_morph_passes_through_every_sequence_image():
    seq = _sequence()
    steps = 3
    frames = seq.frames(steps=steps)
    assert len(frames) == (len(seq) - 1) * steps + 1
    for k, image in enumerate(seq.images):
        np.testing.assert_array_equal(frames[k * steps], image)
    assert all(f.shape == seq.images[0].shape and f.dtype == np.uint8 for f in frames)


def test_frames_stream_from_a_generator():
    gen = _sequence().iter_frames(steps=2)
    assert isinstance(gen, types.GeneratorType)
    first = next(gen)
    assert first.shape == _sequence().images[0].shape


def test_rendered_frames_at_both_ends_of_a_pair_are_the_images():
    seq = _sequence()
    a = image_layer(seq.images[1], seq.masks[1], seq.backgrounds[1])
    b = image_layer(seq.images[2], seq.masks[2], seq.backgrounds[2])
    for t, k in ((0.0, 1), (1.0, 2)):
        frame = render(seq.meshes(1), t, a, b, seq.backgrounds[k])
        # Every pixel, the silhouette's anti-aliased edge and the background
        # included; a few edge pixels the mesh's triangles miss may differ.
        diff = np.abs(frame.astype(int) - seq.images[k]).max(2)
        assert diff.mean() < 0.1
        assert (diff > 8).sum() <= 0.005 * seq.masks[k].sum()


def test_both_sides_of_a_pair_are_meshed_with_a_rim_outside_the_contour():
    seq = _sequence()
    forward, backward = seq.meshes(1)
    assert seq.mesh(1) is forward
    m = len(seq.contours[1])
    assert np.allclose(forward.source[:m], seq.contours[1])
    assert np.allclose(backward.source[:m], seq.contours[2])
    assert np.allclose(backward.target[:m], seq.stage.backward[1])
    # The soft edge of each image is inside its mesh: the mesh at its source
    # covers every pixel the image's alpha covers.
    for mesh, k in ((forward, 1), (backward, 2)):
        layer = image_layer(seq.images[k], seq.masks[k], seq.backgrounds[k])
        from sketchsoup_nb.collection._morph import render_side

        covered = render_side(mesh, 0.0, layer).alpha
        assert np.abs(covered - layer.alpha).max() < 0.05
        assert (~mesh.core).any() and mesh.core.any()


def _pair(image_a, image_b):
    return Sequence.from_images([image_a, image_b], M=60)


def _canvas():
    return np.full((96, 128, 3), 255, np.uint8)


def _body(image, colour):
    """A body with a head and a leg: no symmetry for the contour match to flip."""
    image[34:66, 24:90] = colour
    image[14:34, 24:44] = colour
    image[66:84, 70:84] = colour
    return image


def test_an_extra_limb_fades_in_and_grows_over_the_pair():
    a = _body(_canvas(), (120, 60, 30))
    b = a.copy()
    b[40:52, 90:118] = (120, 60, 30)  # the limb only b has
    seq = _pair(a, b)
    frames = seq.frames(steps=8, rgba=True)
    limb = np.zeros((96, 128), bool)
    limb[38:54, 93:120] = True
    drawn = [float(f[..., 3][limb].sum()) for f in frames]
    assert drawn[0] < 0.02 * drawn[-1]
    assert (np.diff(drawn) >= 0).all(), drawn
    # And the body is never thinned by it: full coverage in its middle.
    assert all((f[40:56, 34:80, 3] == 255).all() for f in frames)


def test_a_morph_of_an_image_to_itself_is_constant():
    a = _canvas()
    a[20:70, 30:100] = (40, 90, 160)
    a[60:80, 40:52] = (200, 30, 30)
    seq = _pair(a, a.copy())
    for frame in seq.frames(steps=6):
        assert np.abs(frame.astype(int) - a).max() <= 2


def _holes(mask):
    import cv2

    _, label = cv2.connectedComponents((~mask).astype(np.uint8), connectivity=4)
    border = np.unique(np.concatenate([label[0], label[-1], label[:, 0], label[:, -1]]))
    return float(((~mask) & ~np.isin(label, border)).sum()) / max(int(mask.sum()), 1)


def test_no_background_shows_inside_the_shapes_of_a_morph():
    data = datasets.synthetic_silhouettes(5, "bottle", seed=3, size=112, dims=2)
    seq = Sequence.from_images(data.images, M=60).align()
    worst_image = max(_holes(m) for m in seq.masks)
    for textures in ("all", "ends"):
        for frame in seq.frames(steps=4, textures=textures, rgba=True):
            assert _holes(frame[..., 3] > 127) <= worst_image + 0.001


def _chroma(image, mask):
    return float(np.hypot(*to_lab(image)[mask][:, 1:].mean(0)))


def test_complementary_colours_keep_their_chroma_through_the_morph():
    a = _body(_canvas(), (40, 70, 200))  # blue
    b = _body(_canvas(), (170, 120, 30))  # brown-orange, nearly opposite in hue
    seq = _pair(a, b)
    ends = min(_chroma(a, seq.masks[0]), _chroma(b, seq.masks[1]))
    inside = np.zeros((96, 128), bool)
    inside[38:62, 30:84] = True
    for textures in ("all", "ends"):
        for frame in seq.frames(steps=8, textures=textures):
            assert _chroma(frame, inside) >= ends - 1.0


def _flat(masks, colours):
    out = []
    for m, c in zip(masks, colours, strict=True):
        im = np.full(m.shape + (3,), 255, np.uint8)
        im[m] = c
        out.append(im)
    return out


def test_ends_frames_contain_only_the_end_images_colours():
    data = datasets.synthetic_silhouettes(5, "bottle", seed=9, size=96, dims=1)
    red, green, blue = (200, 0, 0), (0, 200, 0), (0, 0, 200)
    images = _flat(data.masks, [red, green, green, green, blue])
    seq = Sequence.from_images(images, M=60).align()
    frames = np.stack(seq.frames(steps=3, textures="ends")).astype(int)
    # Red, blue and white mixed give G <= min(R, B); any green would show.
    assert (frames[..., 1] <= np.minimum(frames[..., 0], frames[..., 2]) + 2).all()
    allf = np.stack(seq.frames(steps=3, textures="all")).astype(int)
    assert (allf[..., 1] > np.minimum(allf[..., 0], allf[..., 2]) + 50).any()


def test_texture_anchors():
    np.testing.assert_array_equal(texture_anchors("all", 4), [0, 1, 2, 3])
    np.testing.assert_array_equal(texture_anchors("ends", 5), [0, 4])
    np.testing.assert_array_equal(texture_anchors(3, 7), [0, 3, 6])
    with pytest.raises(InputError, match="textures"):
        texture_anchors("some", 4)
    with pytest.raises(InputError, match="textures"):
        texture_anchors(1, 4)
    with pytest.raises(InputError, match="textures"):
        _sequence().frames(textures=9)


def test_pair_mesh_conforms_to_the_contour_and_stays_inside():
    t = np.linspace(0, 2 * np.pi, 40, endpoint=False)
    r = 30 + 10 * np.cos(4 * t)
    poly = np.column_stack([60 + r * np.cos(t), 60 - r * np.sin(t)])
    mask = np.zeros((120, 120), bool)
    yy, xx = np.mgrid[:120, :120]
    ang = np.arctan2(60 - yy, xx - 60)
    mask[np.hypot(xx - 60, yy - 60) < 30 + 10 * np.cos(4 * ang) - 1] = True
    mesh = pair_mesh(poly, poly + 5, mask, lambda p: p + 5)
    edges = {tuple(e) for e in _edges(mesh.triangles)}
    n = len(poly)
    on_contour = [
        i for i in range(len(mesh.source)) if np.min(np.hypot(*(poly - mesh.source[i]).T)) < 1e-9
    ]
    assert len(on_contour) == n
    assert fold_over_fraction(mesh, 0.0) == 0.0 and fold_over_fraction(mesh, 1.0) == 0.0
    assert len(edges) > 0 and len(mesh.source) > n


def test_fold_over_fraction_counts_turned_triangles():
    src = np.array([[0, 0], [10, 0], [0, 10], [10, 10]], float)
    tri = np.array([[0, 1, 2], [1, 3, 2]])
    dst = src.copy()
    dst[3] = [-5, -5]  # drags one triangle over
    mesh = PairMesh(source=src, target=dst, triangles=tri)
    assert fold_over_fraction(mesh, 0.0) == 0.0
    assert fold_over_fraction(mesh, 1.0) == 0.5


def test_a_morph_streams_to_the_animation_writer(tmp_path):
    from sketchsoup_nb.io import save_animation

    seq = _sequence()
    count = save_animation(seq.iter_frames(steps=2, textures=2), tmp_path / "m.gif", fps=8)
    assert count == (len(seq) - 1) * 2 + 1 and (tmp_path / "m.gif").stat().st_size > 0


def test_direct_morph_runs_from_the_first_image_to_the_last():
    seq = _sequence()
    frames = seq.direct_frames(steps=4)
    assert len(frames) == 5
    np.testing.assert_array_equal(frames[0], seq.images[0])
    np.testing.assert_array_equal(frames[-1], seq.images[-1])
    # In between, the shape moves: the middle frame is neither end image.
    assert not np.array_equal(frames[2], frames[0]) and not np.array_equal(frames[2], frames[-1])
    mesh = seq.direct_mesh()
    assert seq.direct_mesh() is mesh  # triangulated once
    # Its vertices start on the first image's contour and end on the last's partners.
    assert np.allclose(mesh.source[: len(seq.contours[0])], seq.contours[0])
    folds = seq.fold_over(4, direct=True)
    assert folds.shape == (3,) and ((folds >= 0) & (folds <= 1)).all()
    assert seq.fold_over(4).shape == ((len(seq) - 1) * 3,)
