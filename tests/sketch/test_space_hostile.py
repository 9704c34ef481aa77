"""Saved spaces that are damaged or crafted give FormatError, never another error (issue 16)."""

import io
import zipfile

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import sketchsoup_nb as ss
from sketchsoup_nb.errors import FormatError


@pytest.fixture(scope="module")
def saved(tmp_path_factory):
    data = ss.datasets.synthetic_sketches("lamp", views=3, seed=2, size=96)
    path = tmp_path_factory.mktemp("space") / "space.npz"
    ss.register(data.images).save(path)
    return path.read_bytes()


def test_a_tiny_file_claiming_a_huge_array_is_refused_before_reading(tmp_path):
    header = {"descr": "<f8", "fortran_order": False, "shape": (100000, 100000, 100)}
    buf = io.BytesIO()
    np.lib.format.write_array_header_1_0(buf, header)
    path = tmp_path / "bomb.npz"
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as zf:
        zf.writestr("images.npy", np.lib.format.magic(1, 0) + buf.getvalue() + b"\0" * 64)
        zf.writestr("format.npy", b"not an array")
    assert path.stat().st_size < 1000
    with pytest.raises(FormatError, match="images.npy"):
        ss.SketchSpace.load(path)


def test_crafted_fields_are_format_errors(saved, tmp_path):
    with np.load(io.BytesIO(saved)) as z:
        fields = {k: z[k] for k in z.files}
    for name, value in (
        ("params", np.array("{not json")),
        ("history", np.array("[1, 2")),
        ("shape", np.array(["a", "b"])),
        ("mesh_triangles_0", np.full((3, 3), 10**6, np.int64)),
        ("names", np.array(5)),
    ):
        crafted = dict(fields, **{name: value})
        path = tmp_path / f"{name}.npz"
        np.savez(path, **crafted)
        with pytest.raises(FormatError, match=str(path.name)):
            ss.SketchSpace.load(path)


@settings(
    max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(flips=st.lists(st.integers(min_value=0), min_size=1, max_size=4))
def test_mutated_bytes_give_only_format_errors(saved, tmp_path, flips):
    raw = bytearray(saved)
    for f in flips:
        bit = f % (8 * len(raw))
        raw[bit // 8] ^= 1 << (bit % 8)
    path = tmp_path / "mutated.npz"
    path.write_bytes(bytes(raw))
    try:
        ss.SketchSpace.load(path)
    except FormatError:
        pass


def test_weights_that_are_not_real_numbers_are_refused_never_cast(saved, tmp_path):
    from sketchsoup_nb.errors import InputError

    path = tmp_path / "s.npz"
    path.write_bytes(saved)
    space = ss.SketchSpace.load(path)
    for weights in ([0.5, "a", 0.5], [0.5, 0.5j, 0.5], [[1.0], [0.0, 0.0], 0.0], [None, 1, 0]):
        with pytest.raises(InputError, match="weights"):
            space.render(weights)
