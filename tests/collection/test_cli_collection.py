"""The collection sub-commands: index, path, anchors, explore."""

import json
import os

import pytest

from sketchsoup_nb import io
from sketchsoup_nb.cli import main
from sketchsoup_nb.datasets import synthetic_silhouettes


@pytest.fixture(scope="module")
def fish(tmp_path_factory):
    where = tmp_path_factory.mktemp("cli")
    data = synthetic_silhouettes(14, "fish", seed=1, size=96, dims=1, colour=False)
    data.save(where / "fish")
    return where, data


def test_index_path_anchors_explore(fish, capsys):
    where, data = fish
    common = ["--cache", str(where / "c.sqlite"), "--k", "4", "--quiet"]
    assert main(["index", str(where / "fish"), *common]) == 0
    assert "indexed 14 images" in capsys.readouterr().out
    a, b, c = data.names[:3]
    ids = where / "p.txt"
    sheet = where / "p.png"
    assert (
        main(
            [
                "path",
                str(where / "fish"),
                *common,
                "--from",
                a,
                "--to",
                b,
                "--ids",
                str(ids),
                "--sheet",
                str(sheet),
            ]
        )
        == 0
    )
    path = ids.read_text().split()
    assert path[0] == a and path[-1] == b and sheet.stat().st_size > 0
    out = where / "t.json"
    assert (
        main(
            [
                "anchors",
                str(where / "fish"),
                *common,
                "--anchors",
                f"{a},{b},{c}",
                "--ids",
                str(out),
                "--sheet",
                str(where / "t.png"),
            ]
        )
        == 0
    )
    assert {a, b, c} <= set(json.loads(out.read_text())["ids"])
    assert (
        main(
            [
                "explore",
                str(where / "fish"),
                *common,
                "--start",
                a,
                "--length",
                "6",
                "--ids",
                str(where / "e.txt"),
                "--sheet",
                str(where / "e.png"),
            ]
        )
        == 0
    )
    assert len(set((where / "e.txt").read_text().split())) == 6


def test_bad_ids_are_one_line_exit_2(fish, capsys):
    where, data = fish
    common = ["--cache", str(where / "c.sqlite"), "--k", "4", "--quiet"]
    rc = main(
        [
            "path",
            str(where / "fish"),
            *common,
            "--from",
            "nope",
            "--to",
            data.names[0],
            "--ids",
            str(where / "x.txt"),
            "--sheet",
            str(where / "x.png"),
        ]
    )
    err = capsys.readouterr().err
    assert rc == 2 and "not an image" in err and len(err.strip().splitlines()) == 1
    rc = main(
        [
            "anchors",
            str(where / "fish"),
            *common,
            "--anchors",
            f"{data.names[0]},{data.names[0]}",
            "--ids",
            str(where / "x.txt"),
            "--sheet",
            str(where / "x.png"),
        ]
    )
    assert rc == 2 and "more than once" in capsys.readouterr().err


def test_collection_outputs_never_overwrite_inputs_and_ask_for_force(fish, capsys):
    where, data = fish
    common = ["--cache", str(where / "c.sqlite"), "--k", "4", "--quiet"]
    a, b = data.names[:2]
    image = sorted((where / "fish").iterdir())[0]
    before = image.read_bytes()
    args = ["path", str(where / "fish"), *common, "--from", a, "--to", b]
    # The contact sheet aimed at one of the collection's images, even with --force.
    assert main([*args, "--ids", str(where / "q.txt"), "--sheet", str(image), "--force"]) == 2
    assert image.read_bytes() == before
    assert "inputs" in capsys.readouterr().err
    # The cache is an input too.
    assert main([*args, "--ids", str(where / "c.sqlite"), "--sheet", str(where / "q.png")]) == 2
    assert "must end in .txt or .json" in capsys.readouterr().err
    # A second run onto the same files needs --force.
    outs = ["--ids", str(where / "r.txt"), "--sheet", str(where / "r.png")]
    assert main([*args, *outs]) == 0
    (where / "r.txt").write_text("mine\n")
    assert main([*args, *outs]) == 2
    assert (where / "r.txt").read_text() == "mine\n"
    assert "pass --force" in capsys.readouterr().err
    assert main([*args, *outs, "--force"]) == 0
    assert (where / "r.txt").read_text().split()[0] == a


def test_a_file_name_that_is_not_utf8_goes_through_path_and_explore(tmp_path, capsys):
    # Issue 16, item 6: such a name crashed every command after all the work (the
    # sheet's label segfaulted OpenCV, the ids file was left empty).
    data = synthetic_silhouettes(10, "fish", seed=2, size=96, dims=1, colour=False)
    data.save(tmp_path / "fish")
    odd = b"fish_\xff\xfe"
    os.rename(
        os.fsencode(tmp_path / "fish" / f"{data.names[0]}.png"),
        os.fsencode(tmp_path / "fish") + b"/" + odd + b".png",
    )
    name = os.fsdecode(odd)
    common = ["--cache", str(tmp_path / "c.sqlite"), "--k", "4", "--quiet"]
    ids, sheet = tmp_path / "p.txt", tmp_path / "p.png"
    args = ["--ids", str(ids), "--sheet", str(sheet)]
    assert (
        main(
            ["path", str(tmp_path / "fish"), *common, "--from", name, "--to", data.names[5], *args]
        )
        == 0
    )
    lines = ids.read_bytes().split(b"\n")
    assert lines[0] == odd and lines[-2] == data.names[5].encode()
    assert io.read_image(sheet).shape[0] > 0
    assert "fish_\\udcff\\udcfe" in capsys.readouterr().out
    out = tmp_path / "e.json"
    explore = ["explore", str(tmp_path / "fish"), *common, "--start", name, "--length", "4"]
    assert main([*explore, "--ids", str(out), "--sheet", str(tmp_path / "e.png")]) == 0
    assert json.loads(out.read_text())["ids"][0] == name


@pytest.mark.parametrize(
    "command",
    [
        ["path", "--from", "fish_000", "--to", "{0}"],
        ["anchors", "--anchors", "{0},nope"],
        ["explore", "--start", "nope"],
        ["morph", "--from", "{0}", "--to", "nope", "--out", "m.gif"],
        ["flipbook", "--start", "nope", "--out", "f.gif"],
    ],
)
def test_unknown_ids_are_refused_before_any_image_is_read(fish, tmp_path, capsys, command):
    # Issue 17, item 6: they were reported after the whole folder was indexed.
    where, data = fish
    cache = tmp_path / "never.sqlite"
    args = [a.format(data.names[0]) for a in command]
    args = [str(tmp_path / a) if a.endswith(".gif") else a for a in args]
    rc = main([args[0], str(where / "fish"), "--cache", str(cache), "--quiet", *args[1:]])
    err = capsys.readouterr().err
    assert rc == 2 and "is not an image of" in err and len(err.strip().splitlines()) == 1
    assert not cache.exists()  # nothing was indexed
    if "fish_000" in args:
        assert "did you mean" in err and "fish_0000" in err
