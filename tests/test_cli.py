import subprocess
import sys

import numpy as np
import pytest

import sketchsoup_nb as ss
from sketchsoup_nb import cli, io


def run(*args):
    return subprocess.run(
        [sys.executable, "-m", "sketchsoup_nb.cli", *args], capture_output=True, text=True
    )


def test_help_and_version():
    r = run("--help")
    assert r.returncode == 0 and "samples" in r.stdout and "demo" in r.stdout
    r = run("--version")
    assert r.returncode == 0 and ss.__version__ in r.stdout


def test_no_command_prints_help():
    r = run()
    assert r.returncode == 2 and "usage" in r.stdout


def test_bad_usage_is_one_line_exit_2():
    r = run("samples")
    assert r.returncode == 2
    assert r.stderr.strip().count("\n") <= 1 and "--out" in r.stderr
    assert "Traceback" not in r.stderr


def test_package_error_is_one_line_exit_2(tmp_path):
    r = run("samples", "--out", str(tmp_path), "--size", "7", "--quiet")
    assert r.returncode == 2
    assert "Traceback" not in r.stderr and r.stderr.strip().count("\n") == 0
    assert "size" in r.stderr


def test_unwritable_output_is_one_line_exit_2(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    r = run("samples", "--out", str(blocker / "sub"), "--quiet")
    assert r.returncode == 2, r.stderr
    assert "Traceback" not in r.stderr and r.stderr.strip().count("\n") == 0


def test_samples_writes_loadable_data(tmp_path):
    assert cli.main(["samples", "--out", str(tmp_path), "--size", "128", "--quiet"]) == 0
    sk = sorted((tmp_path / "sketches").iterdir())
    assert [p.name for p in sk] == sorted(ss.datasets.SKETCH_KINDS)
    for folder in sk:
        s = ss.load_sketches(folder)
        assert len(s) == 6 and s.shape == (128, 128)
        corr = io.load_correspondences(folder / "ground_truth.json")
        assert (0, 1) in corr and (1, 0) in corr
        pts = corr[(0, 1)]
        assert ((pts >= 0) & (pts < 128)).all()
    for family in ss.datasets.SILHOUETTE_FAMILIES:
        files = io.list_images(tmp_path / "silhouettes" / family)
        assert len(files) == 120
        img = io.read_image(files[0])
        assert img.shape[2] == 3 and img.min() < 0.9


@pytest.mark.slow
def test_demo_writes_index_with_pictures(tmp_path):
    assert cli.main(["demo", "--out", str(tmp_path), "--size", "256", "--quiet"]) == 0
    index = (tmp_path / "index.html").read_text()
    pictures = sorted(tmp_path.glob("*.png"))
    assert len(pictures) >= 6
    # The media sheet (issue 14): one row per medium, three pictures of the car view each.
    media = io.read_image(tmp_path / "media.png")
    rows = len(cli.DEMO_MEDIA)
    assert media.shape[0] == rows * 256 + (rows - 1) * 6 and media.shape[1] == 3 * 256 + 12
    assert "media.png" in index
    for p in pictures:
        assert p.name in index
        img = io.read_image(p)
        assert img.std() > 0.02, f"{p.name} is a flat picture"
    assert np.isfinite(io.read_image(pictures[0])).all()


def test_register_writes_a_space_that_loads(tmp_path):
    data = ss.datasets.synthetic_sketches("lamp", views=3, seed=2, size=128)
    folder = tmp_path / "lamp"
    data.save(folder)
    corr = tmp_path / "points.json"
    c = data.correspondences(0, 1)[:3]
    io.save_correspondences(corr, {(0, 1): c})
    out = tmp_path / "space.npz"
    code = cli.main(
        ["register", str(folder), "--out", str(out), "--correspondences", str(corr), "--quiet"]
    )
    assert code == 0
    space = ss.SketchSpace.load(out)
    assert space.n == 3 and space.shape == (128, 128)
    p, q, score = space.matches(0, 1)
    for x, y, *_ in c:
        assert np.hypot(p[:, 0] - x, p[:, 1] - y).min() < 1e-3


def test_register_bad_input_is_one_line(tmp_path):
    (tmp_path / "empty").mkdir()
    r = run("register", str(tmp_path / "empty"), "--out", str(tmp_path / "s.npz"), "--quiet")
    assert r.returncode == 2 and "no images" in r.stderr and "Traceback" not in r.stderr


def _sketches(tmp_path):
    data = ss.datasets.synthetic_sketches("lamp", views=3, seed=2, size=96)
    folder = tmp_path / "mine"
    data.save(folder)
    return folder


def test_register_never_overwrites_an_input_sketch(tmp_path, capsys):
    folder = _sketches(tmp_path)
    sketch = io.list_images(folder)[0]
    before = sketch.read_bytes()
    for out in (sketch, sketch.with_suffix(".npz")):
        if out.suffix == ".png":
            # The case: --out is one of the user's drawings.
            code = cli.main(["register", str(folder), "--out", str(out), "--force", "--quiet"])
            assert code == 2
    assert sketch.read_bytes() == before
    err = capsys.readouterr().err
    assert "must end in .npz" in err


def test_existing_outputs_are_overwritten_only_with_force(tmp_path, capsys):
    folder = _sketches(tmp_path)
    space = tmp_path / "space.npz"
    space.write_bytes(b"the user's own file")
    assert cli.main(["register", str(folder), "--out", str(space), "--quiet"]) == 2
    assert space.read_bytes() == b"the user's own file"
    assert "exists; pass --force" in capsys.readouterr().err
    assert cli.main(["register", str(folder), "--out", str(space), "--quiet", "--force"]) == 0
    assert ss.SketchSpace.load(space).n == 3
    out = tmp_path / "r.png"
    out.write_bytes(b"x")
    assert cli.main(["render", str(space), "--weights", "1,0,0", "--out", str(out)]) == 2
    assert out.read_bytes() == b"x"
    assert (
        cli.main(["render", str(space), "--weights", "1,0,0", "--out", str(out), "--force"]) == 0
    )
    assert io.read_image(out).shape[:2] == (96, 96)
    # A wrong extension is refused before any work.
    assert cli.main(["tour", str(space), "--out", str(tmp_path / "t.png")]) == 2
    assert "must end in .gif or .mp4" in capsys.readouterr().err
