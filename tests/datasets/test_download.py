"""Downloads, checksums, archives and the dataset scripts, against 127.0.0.1 only.

A ThreadingHTTPServer on a free loopback port serves a temporary folder. Its
handler answers Range requests (the standard one does not), can be told to
ignore them, and can cut the connection once after K bytes, so resuming,
restarting and completing are all exercised without touching the internet.
"""

import csv
import functools
import hashlib
import http.server
import importlib.util
import io
import json
import re
import socket
import tarfile
import threading
import urllib.parse
import zipfile
from pathlib import Path

import cv2
import numpy as np
import pytest
from PIL import Image

from sketchsoup_nb.datasets import DatasetSpec, download, extract, fetch_dataset
from sketchsoup_nb.datasets._download import RemoteFile, white_on_black
from sketchsoup_nb.errors import FormatError, InputError, SketchSoupError

SCRIPTS = Path(__file__).resolve().parents[2] / "datasets_scripts"


def sha256_of(data):
    return hashlib.sha256(data).hexdigest()


@functools.cache
def load_script(name):
    """Import ``datasets_scripts/<name>.py`` (a folder of scripts, not a package)."""
    spec = importlib.util.spec_from_file_location(
        f"datasets_scripts_{name}", SCRIPTS / f"{name}.py"
    )
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


# ---------------------------------------------------------------------------
# the local server


class RangeHandler(http.server.SimpleHTTPRequestHandler):
    """Serves files with ``Range: bytes=N-`` support and a one-shot connection cut."""

    def do_GET(self):
        srv = self.server
        entry = {"path": self.path, "range": self.headers.get("Range"), "status": 0, "sent": 0}
        srv.log.append(entry)
        path = Path(self.translate_path(self.path))
        if not path.is_file():
            entry["status"] = 404
            self.send_error(404, "Not Found")
            return
        data = path.read_bytes()
        start, status = 0, 200
        match = re.match(r"^bytes=(\d+)-$", entry["range"] or "")
        if match and not srv.ignore_range:
            start, status = int(match.group(1)), 206
            if start >= len(data):
                entry["status"] = 416
                self.send_response(416)
                self.send_header("Content-Range", f"bytes */{len(data)}")
                self.send_header("Content-Length", "0")
                self.end_headers()
                return
        body = data[start:]
        self.send_response(status)
        if status == 206:
            self.send_header("Content-Range", f"bytes {start}-{len(data) - 1}/{len(data)}")
        self.send_header("Content-Length", str(len(body)))
        self.end_headers()
        entry["status"] = status
        cut, srv.cut_after = srv.cut_after, None
        if cut is not None:
            body = body[:cut]
        # Logged before writing: the client can finish reading (and the test
        # read the log) before this thread returns from write().
        entry["sent"] = len(body)
        self.wfile.write(body)
        if cut is not None:
            # Promised Content-Length, delivered less: a dropped connection.
            self.close_connection = True
            self.connection.shutdown(socket.SHUT_RDWR)

    def log_message(self, format, *args):
        pass


class Server(http.server.ThreadingHTTPServer):
    daemon_threads = True

    def handle_error(self, request, client_address):
        # The client may hang up on purpose (timeouts, cuts): nothing to report.
        pass


@pytest.fixture
def server(tmp_path):
    root = tmp_path / "served"
    root.mkdir()
    httpd = Server(("127.0.0.1", 0), functools.partial(RangeHandler, directory=str(root)))
    httpd.root = root
    httpd.log = []
    httpd.ignore_range = False
    httpd.cut_after = None
    port = httpd.server_address[1]
    httpd.url = lambda name: f"http://127.0.0.1:{port}/{urllib.parse.quote(name)}"
    thread = threading.Thread(target=httpd.serve_forever, kwargs={"poll_interval": 0.05})
    thread.start()
    try:
        yield httpd
    finally:
        httpd.shutdown()
        httpd.server_close()
        thread.join(5)


def serve(server, name, data):
    (server.root / name).write_bytes(data)
    return server.url(name)


def random_bytes(n, seed=0):
    return np.random.default_rng(seed).integers(0, 256, n, dtype=np.uint8).tobytes()


# ---------------------------------------------------------------------------
# download


def test_download_verifies_renames_and_reports_progress(server, tmp_path):
    data = random_bytes(50_000)
    url = serve(server, "blob.bin", data)
    calls = []
    dest = download(
        url,
        tmp_path / "cache" / "blob.bin",
        sha256=sha256_of(data),
        progress=lambda done, total: calls.append((done, total)),
        chunk_size=8192,
    )
    assert dest.read_bytes() == data
    assert not dest.with_name("blob.bin.part").exists()
    assert calls[-1] == (len(data), len(data))
    assert [c[0] for c in calls] == sorted(c[0] for c in calls)


def test_download_advances_a_tqdm_bar(server, tmp_path):
    from tqdm import tqdm

    data = random_bytes(20_000)
    url = serve(server, "blob.bin", data)
    with tqdm(file=io.StringIO()) as bar:
        download(url, tmp_path / "blob.bin", progress=bar, chunk_size=4096)
        assert bar.n == len(data)
        assert bar.total == len(data)


def test_progress_true_shows_a_tqdm_bar(server, tmp_path, capsys):
    url = serve(server, "blob.bin", random_bytes(4000))
    download(url, tmp_path / "blob.bin", progress=True)
    assert "blob.bin" in capsys.readouterr().err


def test_existing_file_with_right_checksum_is_not_fetched_again(server, tmp_path):
    data = random_bytes(1000)
    url = serve(server, "blob.bin", data)
    dest = download(url, tmp_path / "blob.bin", sha256=sha256_of(data))
    assert len(server.log) == 1
    assert download(url, dest, sha256=sha256_of(data)) == dest
    assert len(server.log) == 1


def test_corrupted_download_fails_its_checksum_and_leaves_nothing(server, tmp_path):
    original = random_bytes(10_000, seed=1)
    url = serve(server, "blob.bin", random_bytes(10_000, seed=2))
    dest = tmp_path / "blob.bin"
    with pytest.raises(FormatError) as err:
        download(url, dest, sha256=sha256_of(original))
    message = str(err.value)
    assert url in message
    assert sha256_of(original) in message
    assert sha256_of((server.root / "blob.bin").read_bytes()) in message
    assert not dest.exists()
    assert not dest.with_name("blob.bin.part").exists()


def test_md5_is_checked_when_that_is_all_there_is(server, tmp_path):
    data = random_bytes(3000)
    url = serve(server, "blob.bin", data)
    good = hashlib.md5(data).hexdigest()
    assert download(url, tmp_path / "a.bin", md5=good).read_bytes() == data
    with pytest.raises(FormatError, match="MD5"):
        download(url, tmp_path / "b.bin", md5="0" * 32)


def test_interrupted_download_resumes_with_a_range_request(server, tmp_path):
    data = random_bytes(300_000)
    url = serve(server, "big.bin", data)
    dest = tmp_path / "big.bin"
    part = tmp_path / "big.bin.part"
    server.cut_after = 100_000
    with pytest.raises(SketchSoupError) as err:
        download(url, dest, sha256=sha256_of(data), chunk_size=16_384, timeout=5)
    assert not isinstance(err.value, FormatError)
    assert "resume" in str(err.value) and url in str(err.value)
    assert part.stat().st_size == 100_000
    assert not dest.exists()

    download(url, dest, sha256=sha256_of(data), chunk_size=16_384, timeout=5)
    assert dest.read_bytes() == data
    assert not part.exists()
    first, second = server.log
    assert first["range"] is None
    assert second["range"] == "bytes=100000-" and second["status"] == 206
    assert first["sent"] + second["sent"] == len(data)


def test_server_that_ignores_range_still_ends_correct(server, tmp_path):
    data = random_bytes(120_000)
    url = serve(server, "big.bin", data)
    dest = tmp_path / "big.bin"
    server.cut_after = 50_000
    server.ignore_range = True
    with pytest.raises(SketchSoupError):
        download(url, dest, sha256=sha256_of(data), timeout=5)
    download(url, dest, sha256=sha256_of(data), timeout=5)
    assert dest.read_bytes() == data
    assert server.log[1]["range"] == "bytes=50000-"
    assert server.log[1]["status"] == 200


def test_part_file_already_complete_gets_416_and_is_kept(server, tmp_path):
    data = random_bytes(5000)
    url = serve(server, "blob.bin", data)
    dest = tmp_path / "blob.bin"
    (tmp_path / "blob.bin.part").write_bytes(data)
    download(url, dest, sha256=sha256_of(data))
    assert dest.read_bytes() == data
    assert server.log[0]["status"] == 416


def test_missing_url_names_the_url(server, tmp_path):
    url = server.url("nowhere.zip")
    with pytest.raises(SketchSoupError) as err:
        download(url, tmp_path / "nowhere.zip")
    assert not isinstance(err.value, FormatError)
    assert url in str(err.value) and "404" in str(err.value)
    assert not (tmp_path / "nowhere.zip").exists()


def test_unreachable_host_is_a_clear_error(tmp_path):
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    url = f"http://127.0.0.1:{port}/x.zip"
    with pytest.raises(SketchSoupError, match=re.escape(url)):
        download(url, tmp_path / "x.zip", timeout=5)


@pytest.mark.parametrize(
    "kwargs",
    [
        {"url": "ftp://example.org/x.zip"},
        {"url": "not a url"},
        {"sha256": "abc"},
        {"md5": "z" * 32},
        {"chunk_size": 0},
        {"progress": 3},
    ],
)
def test_bad_arguments_are_input_errors(tmp_path, kwargs):
    args = {"url": "http://127.0.0.1:9/x.zip", **kwargs}
    with pytest.raises(InputError):
        download(args.pop("url"), tmp_path / "x.zip", **args)


# ---------------------------------------------------------------------------
# extract


def make_tar(path, members, mode="w:gz"):
    with tarfile.open(path, mode) as tf:
        for name, data in members.items():
            info = tarfile.TarInfo(name)
            info.size = len(data)
            tf.addfile(info, io.BytesIO(data))
    return path


@pytest.mark.parametrize("mode", ["w", "w:gz", "w:bz2", "w:xz"])
def test_extract_tar_formats(tmp_path, mode):
    archive = make_tar(tmp_path / "a.tar.x", {"d/one.txt": b"1", "two.txt": b"22"}, mode)
    out = extract(archive, tmp_path / "out")
    assert (out / "d" / "one.txt").read_bytes() == b"1"
    assert (out / "two.txt").read_bytes() == b"22"


def test_extract_zip(tmp_path):
    with zipfile.ZipFile(tmp_path / "a.zip", "w") as zf:
        zf.writestr("d/one.txt", b"1")
    assert (extract(tmp_path / "a.zip", tmp_path / "out") / "d" / "one.txt").read_bytes() == b"1"


@pytest.mark.parametrize("name", ["../evil.txt", "d/../../evil.txt", "/tmp/evil.txt"])
def test_path_traversal_in_a_tar_is_refused(tmp_path, name):
    archive = make_tar(tmp_path / "bad.tar.gz", {"fine.txt": b"ok", name: b"evil"})
    out = tmp_path / "deep" / "out"
    with pytest.raises(FormatError, match="outside"):
        extract(archive, out)
    assert not (tmp_path / "deep" / "evil.txt").exists()
    assert not (out / "fine.txt").exists()


def test_link_out_of_a_tar_is_refused(tmp_path):
    archive = tmp_path / "link.tar"
    with tarfile.open(archive, "w") as tf:
        info = tarfile.TarInfo("passwd")
        info.type = tarfile.SYMTYPE
        info.linkname = "../../etc/passwd"
        tf.addfile(info)
    with pytest.raises(FormatError, match="outside"):
        extract(archive, tmp_path / "out")


def test_a_symlink_chain_longer_than_path_max_writes_nothing_outside(tmp_path):
    # The shape of CVE-2025-4517: a chain of links whose resolved path is longer
    # than PATH_MAX, then a link through it and a file written through that.
    archive = tmp_path / "chain.tar"
    outside = tmp_path / "victim.txt"
    outside.write_text("mine")
    step = "d" * 200
    with tarfile.open(archive, "w") as tf:
        path = ""
        for i in range(20):
            info = tarfile.TarInfo(f"{path}{step}")
            info.type = tarfile.DIRTYPE
            tf.addfile(info)
            link = tarfile.TarInfo(f"{path}l{i}")
            link.type = tarfile.SYMTYPE
            link.linkname = step
            tf.addfile(link)
            path += f"l{i}/"
        escape = tarfile.TarInfo("escape")
        escape.type = tarfile.SYMTYPE
        escape.linkname = path + "../" * 21 + "victim.txt"
        tf.addfile(escape)
        data = tarfile.TarInfo("escape")
        data.size = 4
        tf.addfile(data, io.BytesIO(b"evil"))
    with pytest.raises(FormatError, match="link"):
        extract(archive, tmp_path / "out")
    assert outside.read_text() == "mine"
    assert not any((tmp_path / "out").iterdir())


def test_hard_links_and_special_files_in_a_tar_are_refused(tmp_path):
    for kind in (tarfile.LNKTYPE, tarfile.FIFOTYPE, tarfile.CHRTYPE):
        archive = tmp_path / f"k{kind!r}.tar"
        with tarfile.open(archive, "w") as tf:
            info = tarfile.TarInfo("fine.txt")
            info.size = 2
            tf.addfile(info, io.BytesIO(b"ok"))
            odd = tarfile.TarInfo("odd")
            odd.type = kind
            odd.linkname = "fine.txt"
            tf.addfile(odd)
        with pytest.raises(FormatError, match="odd"):
            extract(archive, tmp_path / "out")
        assert not (tmp_path / "out" / "fine.txt").exists()


def test_a_symlink_in_a_zip_is_refused(tmp_path):
    archive = tmp_path / "link.zip"
    with zipfile.ZipFile(archive, "w") as zf:
        info = zipfile.ZipInfo("passwd")
        info.external_attr = 0o120777 << 16
        zf.writestr(info, "/etc/passwd")
    with pytest.raises(FormatError, match="link"):
        extract(archive, tmp_path / "out")
    assert not (tmp_path / "out" / "passwd").exists()


def test_overlong_member_names_are_refused(tmp_path):
    for name in ("a" * 300 + ".txt", "/".join(["d" * 100] * 12) + "/x.txt"):
        archive = make_tar(tmp_path / "long.tar", {name: b"x"}, "w")
        with pytest.raises(FormatError, match="long"):
            extract(archive, tmp_path / "out")


def test_archive_bombs_are_refused_before_filling_the_disk(tmp_path):
    with zipfile.ZipFile(tmp_path / "bomb.zip", "w", zipfile.ZIP_DEFLATED) as zf:
        zf.writestr("zeros.bin", bytes(5_000_000))
    assert (tmp_path / "bomb.zip").stat().st_size < 50_000
    with pytest.raises(FormatError, match="bomb"):
        extract(tmp_path / "bomb.zip", tmp_path / "out", max_bytes=1_000_000)
    assert not (tmp_path / "out" / "zeros.bin").exists()
    tar = make_tar(tmp_path / "bomb.tar.gz", {"a.bin": bytes(3_000_000), "b": bytes(10)})
    with pytest.raises(FormatError, match="bomb"):
        extract(tar, tmp_path / "out2", max_bytes=1_000_000)
    # Within the budget, the same archives unpack.
    assert (
        extract(tar, tmp_path / "out3", max_bytes=4_000_000) / "a.bin"
    ).stat().st_size == 3_000_000


def test_a_zip_that_lies_about_its_size_is_stopped_while_writing(tmp_path):
    archive = tmp_path / "liar.zip"
    with zipfile.ZipFile(archive, "w", zipfile.ZIP_STORED) as zf:
        zf.writestr("big.bin", bytes(2_000_000))
    raw = bytearray(archive.read_bytes())
    # Claim 10 bytes in the central directory (the size the budget is checked on).
    cd = raw.rfind(b"PK\x01\x02")
    raw[cd + 24 : cd + 28] = (10).to_bytes(4, "little")
    archive.write_bytes(bytes(raw))
    with pytest.raises(FormatError):
        extract(archive, tmp_path / "out", max_bytes=1_000_000)


def test_a_link_already_in_the_destination_does_not_carry_members_out(tmp_path):
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    out = tmp_path / "out"
    out.mkdir()
    (out / "d").symlink_to(elsewhere, target_is_directory=True)
    archive = make_tar(tmp_path / "a.tar", {"d/planted.txt": b"evil"}, "w")
    with pytest.raises(FormatError, match="outside"):
        extract(archive, out)
    assert not (elsewhere / "planted.txt").exists()


def test_path_traversal_in_a_zip_is_refused(tmp_path):
    with zipfile.ZipFile(tmp_path / "bad.zip", "w") as zf:
        zf.writestr("../evil.txt", b"evil")
    with pytest.raises(FormatError, match="outside"):
        extract(tmp_path / "bad.zip", tmp_path / "out")
    assert not (tmp_path / "evil.txt").exists()


def test_corrupt_archives_are_format_errors(tmp_path):
    good = make_tar(tmp_path / "good.tar.gz", {"a.bin": random_bytes(200_000)})
    truncated = tmp_path / "cut.tar.gz"
    truncated.write_bytes(good.read_bytes()[:30_000])
    noise = tmp_path / "noise.zip"
    noise.write_bytes(random_bytes(1000))
    for path in (truncated, noise):
        with pytest.raises(FormatError, match=re.escape(path.name)):
            extract(path, tmp_path / "out")


# ---------------------------------------------------------------------------
# fetch_dataset


def copy_convert(raw_dir, out_dir):
    for p in Path(raw_dir).rglob("*.txt"):
        (Path(out_dir) / p.name).write_bytes(p.read_bytes())


def test_unpublished_checksum_is_trusted_on_first_use_then_enforced(server, tmp_path, capsys):
    archive = make_tar(tmp_path / "d.tar.gz", {"a.txt": b"first"})
    url = serve(server, "d.tar.gz", archive.read_bytes())
    spec = DatasetSpec("toy", "https://example.org/toy", [RemoteFile(url)], copy_convert, "L", "C")
    cache = tmp_path / "cache"
    out = fetch_dataset(spec, tmp_path / "out", cache=cache)
    assert (out / "a.txt").read_bytes() == b"first"
    record = json.loads((cache / "checksums.json").read_text())
    assert record[url]["sha256"] == sha256_of(archive.read_bytes())
    assert "no checksum is published" in capsys.readouterr().err
    source = (out / "SOURCE.txt").read_text()
    assert url in source and record[url]["sha256"] in source and "first use" in source
    fetch_dataset(spec, tmp_path / "out", cache=cache)  # checked against the record, offline
    assert len(server.log) == 1

    # The publisher's file changes: the record catches it.
    make_tar(tmp_path / "d.tar.gz", {"a.txt": b"second"})
    serve(server, "d.tar.gz", (tmp_path / "d.tar.gz").read_bytes())
    (cache / "toy" / "d.tar.gz").unlink()
    with pytest.raises(FormatError, match="checksums.json"):
        fetch_dataset(spec, tmp_path / "out2", cache=cache)


def test_overrides_must_say_which_file(tmp_path):
    files = [RemoteFile("http://127.0.0.1:9/a.zip"), RemoteFile("http://127.0.0.1:9/b.zip")]
    spec = DatasetSpec("two", "https://example.org", files, copy_convert, "L", "C")
    with pytest.raises(InputError, match="a.zip"):
        fetch_dataset(spec, tmp_path / "out", cache=tmp_path, sha256="0" * 64)
    with pytest.raises(InputError, match="unknown"):
        fetch_dataset(spec, tmp_path / "out", cache=tmp_path, url={"c.zip": "http://x/c.zip"})


def test_white_on_black_inverts_black_on_white():
    image = np.full((20, 20), 255, np.uint8)
    image[5:15, 5:15] = 0
    mask, inverted = white_on_black(image)
    assert inverted and mask[10, 10] == 255 and mask[0, 0] == 0
    dim = np.zeros((20, 20), np.uint8)
    dim[5:15, 5:15] = 16  # a faint mask still has a shape
    assert white_on_black(dim)[0][10, 10] == 255
    with pytest.raises(FormatError, match="blank"):
        white_on_black(np.zeros((5, 5), np.uint8))


# ---------------------------------------------------------------------------
# the dataset scripts, end to end


def script_args(server, name, data, tmp_path, *extra):
    url = serve(server, name, data)
    return [
        *extra,
        "--url",
        url,
        "--sha256",
        sha256_of(data),
        "--out",
        str(tmp_path / "out"),
        "--cache",
        str(tmp_path / "cache"),
        "--quiet",
    ]


def gif_bytes(array):
    buf = io.BytesIO()
    Image.fromarray(array).convert("P").save(buf, format="GIF")
    return buf.getvalue()


def ellipse(h, w, fg, bg):
    image = np.full((h, w), bg, np.uint8)
    cv2.ellipse(image, (w // 2, h // 2), (w // 3, h // 4), 0, 0, 360, int(fg), -1)
    return image


def test_mpeg7_script(server, tmp_path):
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as zf:
        zf.writestr("original/apple-1.gif", gif_bytes(ellipse(60, 80, 255, 0)))
        zf.writestr("original/bat-2.gif", gif_bytes(ellipse(50, 70, 0, 255)))  # inverted
        zf.writestr("original/rat-09.gif", gif_bytes(ellipse(40, 40, 255, 0)))
        zf.writestr("original/confusions.gif", gif_bytes(ellipse(40, 40, 255, 0)))
        zf.writestr("original/shapedata.eps", b"%!PS")
    args = script_args(server, "MPEG7dataset.zip", buf.getvalue(), tmp_path)
    assert load_script("mpeg7").main(args) == 0
    out = tmp_path / "out"
    assert sorted(p.name for p in out.glob("*.png")) == ["apple-1.png", "bat-2.png"]
    for name, shape in (("apple-1.png", (60, 80)), ("bat-2.png", (50, 70))):
        image = cv2.imread(str(out / name), cv2.IMREAD_UNCHANGED)
        assert image.shape == shape and image.dtype == np.uint8
        assert set(np.unique(image)) == {0, 255}
        assert image[0, 0] == 0 and image[shape[0] // 2, shape[1] // 2] == 255
    assert "MPEG7dataset.zip" in (out / "SOURCE.txt").read_text()


def ndjson_line(key_id, strokes, recognized=True):
    record = {
        "word": "shoe",
        "countrycode": "GB",
        "timestamp": "2017-03-01 10:00:00.0 UTC",
        "recognized": recognized,
        "key_id": key_id,
        "drawing": strokes,
    }
    return json.dumps(record) + "\n"


# A horizontal stroke across the whole box at y = 128 and a short vertical one.
CROSS = [[[0, 255], [128, 128]], [[128, 128], [100, 156]]]
BOX = [[[0, 200, 200, 0, 0], [0, 0, 200, 200, 0]], [[100], [100]]]


def test_quickdraw_script_renders_strokes_black_on_white(server, tmp_path):
    data = (ndjson_line("111", CROSS) + ndjson_line("222", BOX, recognized=False)).encode()
    args = script_args(
        server, "shoe.ndjson", data, tmp_path, "--categories", "shoe", "--per-category", "2"
    )
    assert load_script("quickdraw").main(args) == 0
    out = tmp_path / "out"
    with open(out / "manifest.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert [r["key_id"] for r in rows] == ["111", "222"]
    assert [r["file"] for r in rows] == ["shoe/shoe_000.png", "shoe/shoe_001.png"]
    cross = cv2.imread(str(out / "shoe" / "shoe_000.png"), cv2.IMREAD_UNCHANGED)
    assert cross.shape == (256, 256) and cross.dtype == np.uint8
    assert cross[126:130, 126:130].min() < 64  # where the strokes cross, the centre
    assert cross[20, 20] == 255 and cross[235, 235] == 255
    ink_columns = np.flatnonzero((cross < 128).any(axis=0))
    assert 9 <= ink_columns[0] <= 14 and 241 <= ink_columns[-1] <= 246  # scaled, with margin
    box = cv2.imread(str(out / "shoe" / "shoe_001.png"), cv2.IMREAD_UNCHANGED)
    assert box[128, 128] < 128  # the one-point tap in the middle of the box
    assert len((out / "shoe" / "shoe.ndjson").read_text().splitlines()) == 2


def test_quickdraw_script_takes_several_categories_from_a_template(server, tmp_path, capsys):
    serve(server, "shoe.ndjson", (ndjson_line("1", CROSS) + ndjson_line("2", BOX)).encode())
    serve(server, "hot air balloon.ndjson", ndjson_line("3", BOX).encode())
    template = server.url("x").replace("x", "{category}.ndjson")
    argv = ["--categories", "shoe,hot air balloon", "--per-category", "1", "--url", template]
    argv += ["--out", str(tmp_path / "out"), "--cache", str(tmp_path / "cache"), "--quiet"]
    assert load_script("quickdraw").main(argv) == 0
    with open(tmp_path / "out" / "manifest.csv", newline="") as f:
        assert [r["key_id"] for r in csv.DictReader(f)] == ["1", "3"]
    assert (tmp_path / "out" / "hot_air_balloon" / "hot_air_balloon_000.png").is_file()
    assert len(json.loads((tmp_path / "cache" / "checksums.json").read_text())) == 2
    assert "no checksum is published" in capsys.readouterr().err


def test_quickdraw_script_refuses_sha256_for_several_categories(tmp_path, capsys):
    argv = ["--categories", "shoe,horse", "--sha256", "0" * 64, "--out", str(tmp_path)]
    with pytest.raises(SystemExit) as exit_:
        load_script("quickdraw").main(argv)
    assert exit_.value.code == 2
    assert "exactly one category" in capsys.readouterr().err


def png_bytes(array):
    ok, buf = cv2.imencode(".png", array)
    assert ok
    return buf.tobytes()


def test_leaves_script(server, tmp_path):
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as zf:
        root = "100 leaves plant species/data"
        zf.writestr(f"{root}/Acer Campestre/1.png", png_bytes(ellipse(300, 200, 0, 255)))
        zf.writestr(f"{root}/Quercus_Robur/1.png", png_bytes(ellipse(600, 800, 255, 0)))
        zf.writestr("100 leaves plant species/data_Sha_64.txt", b"1,0.1\n")
    args = script_args(server, "100 leaves plant species.zip", buf.getvalue(), tmp_path)
    assert load_script("leaves").main(args) == 0
    out = tmp_path / "out"
    assert sorted(p.name for p in out.glob("*.png")) == [
        "Acer_Campestre_1.png",
        "Quercus_Robur_1.png",
    ]
    sizes = {}
    for path in out.glob("*.png"):
        image = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
        sizes[path.name] = image.shape
        assert set(np.unique(image)) == {0, 255}
        assert image[0, 0] == 0 and image[image.shape[0] // 2, image.shape[1] // 2] == 255
    assert sizes == {"Acer_Campestre_1.png": (300, 200), "Quercus_Robur_1.png": (384, 512)}
    with open(out / "labels.csv", newline="") as f:
        species = {r["file"]: r["species"] for r in csv.DictReader(f)}
    assert species["Acer_Campestre_1.png"] == "Acer Campestre"


def jpeg_bytes(array):
    ok, buf = cv2.imencode(".jpg", array, [cv2.IMWRITE_JPEG_QUALITY, 90])
    assert ok
    return buf.tobytes()


def test_weizmann_horses_script(server, tmp_path):
    mask = ellipse(90, 120, 255, 0)
    photo = np.zeros((135, 180, 3), np.uint8)
    photo[:] = (200, 100, 50)  # BGR; the background below is another colour
    photo[:20] = (0, 255, 0)
    archive = make_tar(
        tmp_path / "weizmann_horse_db.tar.gz",
        {
            "weizmann_horse_db/figure_ground/horse001.jpg": jpeg_bytes(mask),
            "weizmann_horse_db/rgb/horse001.jpg": jpeg_bytes(photo),
            "weizmann_horse_db/gray/horse001.jpg": jpeg_bytes(photo[..., 0]),
        },
    )
    args = script_args(server, "weizmann_horse_db.tar.gz", archive.read_bytes(), tmp_path)
    assert load_script("weizmann_horses").main(args) == 0
    out = tmp_path / "out"
    got_mask = cv2.imread(str(out / "mask" / "horse001.png"), cv2.IMREAD_UNCHANGED)
    fg = cv2.imread(str(out / "fg_white" / "horse001.png"), cv2.IMREAD_UNCHANGED)
    assert got_mask.shape == (90, 120) and fg.shape == (90, 120, 3)
    assert set(np.unique(got_mask)) == {0, 255}
    assert np.mean(got_mask == mask) > 0.98
    assert (fg[got_mask == 0] == 255).all()
    inside = fg[got_mask == 255].reshape(-1, 3).mean(axis=0)
    assert np.abs(inside - (200, 100, 50)).max() < 15


def test_script_reports_a_checksum_mismatch(server, tmp_path, capsys):
    url = serve(server, "MPEG7dataset.zip", b"not the archive")
    argv = ["--url", url, "--sha256", "0" * 64, "--out", str(tmp_path / "out")]
    argv += ["--cache", str(tmp_path / "cache"), "--quiet"]
    assert load_script("mpeg7").main(argv) == 1
    err = capsys.readouterr().err
    assert "error:" in err and url in err and "0" * 64 in err
    assert not (tmp_path / "cache" / "mpeg7" / "MPEG7dataset.zip").exists()
