"""The on-disk cache of a collection: one SQLite file in WAL mode.

Every row is keyed by content hashes of the images and a digest of the
parameters that produced it, so renaming a file costs nothing, changing its
bytes invalidates its rows, and two parameter settings share one file. Each
row carries a CRC-32 of its blobs, checked on read: a damaged row is a
:class:`~sketchsoup_nb.errors.FormatError`, never a silently wrong shape.
Only the main process writes; workers return results, and each batch is one
committed transaction, so a killed build loses at most the batch in flight.

The store owns its keys and its encoding: it derives every parameter digest
from the collection's settings, keeps histograms as uint8 counts and gives
them back as :class:`~sketchsoup_nb.shape.Descriptor`, and its callers speak
positions, never hashes: file positions while the folder is read
(:meth:`Store.open_images`), image indices once the usable images are chosen
(:meth:`Store.select`).
"""

import hashlib
import json
import os
import sqlite3
import zlib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import FormatError, InputError, SketchSoupError
from ..shape import Descriptor, tangent_angles
from ._graph import PREFILTER

__all__ = [
    "FORMAT",
    "SHAPE_PARAMS",
    "VERSION",
    "Store",
    "StoredDescriptor",
    "failed_row",
    "params_key",
    "shape_row",
]

FORMAT = "sketchsoup_nb.collection"
VERSION = 1

#: The settings a contour and its descriptor depend on (the key of the shapes;
#: matches add ``occlusion``, triplet energies ``lam`` too).
SHAPE_PARAMS = ("M", "kind", "n_dist", "n_theta", "log_base", "smooth", "global", "angle_bins")

_SCHEMA = """
CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);
CREATE TABLE IF NOT EXISTS shapes (
    hash TEXT NOT NULL, params TEXT NOT NULL, ok INTEGER NOT NULL, reason TEXT,
    height INTEGER, width INTEGER, mean_distance REAL,
    contour BLOB, counts BLOB, reflected BLOB, global BLOB, crc INTEGER,
    PRIMARY KEY (hash, params));
CREATE TABLE IF NOT EXISTS matches (
    a TEXT NOT NULL, b TEXT NOT NULL, params TEXT NOT NULL,
    distance REAL NOT NULL, pairs BLOB NOT NULL, crc INTEGER NOT NULL,
    PRIMARY KEY (a, b, params));
CREATE TABLE IF NOT EXISTS energies (
    middle TEXT NOT NULL, params TEXT NOT NULL, neighbours TEXT NOT NULL,
    energies BLOB NOT NULL, crc INTEGER NOT NULL,
    PRIMARY KEY (middle, params));
"""

#: Added after version 1 was first written; created on open when missing.
_GRAPHS = """
CREATE TABLE IF NOT EXISTS graphs (
    key TEXT PRIMARY KEY, pairs INTEGER NOT NULL, edges BLOB NOT NULL,
    distances BLOB NOT NULL, crc INTEGER NOT NULL);
"""


def params_key(params):
    """A short stable digest of a parameter dictionary (plus the format version)."""
    text = json.dumps({"version": VERSION, **params}, sort_keys=True)
    return hashlib.sha1(text.encode()).hexdigest()[:16]


def _crc(*blobs):
    c = 0
    for b in blobs:
        c = zlib.crc32(b if b is not None else b"", c)
    return c


def _file_hash(path):
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def _counts(histograms):
    """Hard-binned histograms of M points (counts of the M - 1 others / (M - 1)) as counts."""
    return np.rint(histograms * float(len(histograms) - 1)).astype(np.uint8)


def _decode(kind, counts, reflected, contour, mean_distance, bins):
    """The descriptor the cache keeps as counts (and how a StoredDescriptor is unpickled)."""
    scale = float(len(counts) - 1)
    n_dist, n_theta, log_base = bins
    return StoredDescriptor(
        kind=kind,
        histograms=counts / scale,
        reflected=reflected / scale,
        contour=contour,
        tangents=tangent_angles(contour),
        mean_distance=mean_distance,
        n_dist=n_dist,
        n_theta=n_theta,
        log_base=log_base,
        counts=counts,
        reflected_counts=reflected,
    )


#: Seconds to wait for another process's lock on the cache.
LOCK_WAIT = 30.0


def _journal(db):
    """Write-ahead logging, once the file is known to be ours; a read-only cache keeps its mode."""
    try:
        db.execute("PRAGMA journal_mode=WAL")
        # NORMAL is durable in WAL mode against a killed process; only a
        # power cut can lose the last transactions, never corrupt the file.
        db.execute("PRAGMA synchronous=NORMAL")
    except sqlite3.OperationalError:
        pass


def _open_error(path, exc):
    """The true reason an SQLite file could not be opened or read."""
    text = str(exc).lower()
    if "locked" in text or "busy" in text:
        return SketchSoupError(
            f"cache '{path}' is locked by another process (waited {LOCK_WAIT:g} s); wait for "
            "it to finish and run again"
        )
    if "unable to open" in text:
        return InputError(f"cache '{path}' cannot be opened ({exc}): check its permissions")
    return FormatError(f"cache '{path}' could not be read ({exc}); pass another cache= file")


@dataclass(frozen=True, eq=False)
class StoredDescriptor(Descriptor):
    """A :class:`~sketchsoup_nb.shape.Descriptor` read from the cache.

    The same descriptor in every respect, but it keeps the uint8 histogram
    counts it was decoded from and pickles as them (8 times smaller than
    float64 histograms), so that the tasks carrying descriptors to worker
    processes or a Dask cluster stay small and cost the sender no
    re-encoding; unpickling restores the same histograms, bit for bit.

    Attributes
    ----------
    counts, reflected_counts : uint8 (M, n_dist * n_theta)
        The histograms times M - 1, as the cache holds them.
    """

    counts: np.ndarray = field(default=None, repr=False)
    reflected_counts: np.ndarray = field(default=None, repr=False)

    def __reduce__(self):
        bins = (self.n_dist, self.n_theta, self.log_base)
        counts = (self.counts, self.reflected_counts)
        return _decode, (self.kind, *counts, self.contour, self.mean_distance, bins)


def shape_row(position, desc, global_descriptor, size):
    """The cache row of one image's shape (made by a worker, kept by :meth:`Store.put_shapes`).

    Parameters
    ----------
    position : int
        The file's position in :meth:`Store.open_images`.
    desc : Descriptor
        Its contour and shape context; the histograms are kept as uint8
        counts (a histogram counts the M - 1 other points, so they are exact
        while no bin holds more than 255: always for M <= 256).
    global_descriptor : ndarray of float64
    size : tuple of int
        The image's (height, width).

    Returns
    -------
    dict
    """
    return {
        "position": position,
        "ok": True,
        "shape": tuple(size),
        "mean_distance": desc.mean_distance,
        "contour": desc.contour,
        "counts": _counts(desc.histograms),
        "reflected": _counts(desc.reflected),
        "global": global_descriptor,
    }


def failed_row(position, reason):
    """What the cache keeps of an image whose foreground could not be found."""
    return {"position": position, "ok": False, "reason": str(reason)}


class Store:
    """Read and write the cache file of one collection.

    Parameters
    ----------
    path : str or Path or None
        The SQLite file; created with the schema when missing or empty. None
        keeps everything in memory.
    settings : dict
        The collection's settings: every name of :data:`SHAPE_PARAMS`,
        ``occlusion`` and ``lam``. The digests the rows are keyed by are
        derived from them.

    Raises
    ------
    FormatError
        The file is not SQLite, is damaged, is another program's database, or
        was written by another format version.
    """

    def __init__(self, path, settings):
        self.path = None if path is None else Path(path)
        self.db = self._open(path)
        self.settings = dict(settings)
        shape = {k: self.settings[k] for k in SHAPE_PARAMS}
        matches = {**shape, "occlusion": self.settings["occlusion"]}
        self._keys = {
            "shapes": params_key(shape),
            "matches": params_key(matches),
            "energies": params_key({**matches, "lam": self.settings["lam"]}),
        }
        self._files = []
        self._rows = {}
        self._hashes = []
        self._where = {}
        #: The rank of every selected image in content-hash order: the
        #: orientation of the stored matches and the order of stored neighbours.
        self.order = np.empty(0, np.int64)

    def _check_path(self):
        """Refuse, with its true reason, a cache path that cannot be a cache file."""
        p = self.path
        if p.is_dir():
            raise InputError(
                f"cache '{p}' is a folder; give a file name, e.g. '{p / 'cache.sqlite'}'"
            )
        folder = p.parent
        if not folder.is_dir():
            raise InputError(f"cache '{p}': its folder '{folder}' does not exist; create it first")
        if not p.exists() and not os.access(folder, os.W_OK):
            raise InputError(
                f"cache '{p}' cannot be created: the folder '{folder}' is read-only; pass a "
                "cache= file in a folder you can write"
            )

    def _open(self, path):
        if self.path is not None:
            self._check_path()
        fresh = self.path is None or not self.path.exists() or self.path.stat().st_size == 0
        try:
            db = sqlite3.connect(":memory:" if path is None else self.path, timeout=LOCK_WAIT)
            # Read what the file is before changing anything in it: a foreign
            # SQLite file must come out of here as it went in.
            tables = {r[0] for r in db.execute("SELECT name FROM sqlite_master")}
        except sqlite3.OperationalError as exc:
            raise _open_error(self.path, exc) from None
        except sqlite3.DatabaseError as exc:
            raise FormatError(
                f"cache '{self.path}' is not a sketchsoup_nb collection cache ({exc}); "
                "pass another cache= file (or delete it if it is an old cache of ours)"
            ) from None
        if fresh or not tables:
            _journal(db)
            with db:
                db.executescript(_SCHEMA + _GRAPHS)
                db.executemany(
                    "INSERT OR REPLACE INTO meta VALUES (?, ?)",
                    [("format", FORMAT), ("version", str(VERSION))],
                )
            return db
        if "meta" not in tables:
            raise FormatError(
                f"cache '{self.path}' is an SQLite file of another program (no 'meta' table); "
                "pass a new cache= file"
            )
        meta = dict(db.execute("SELECT key, value FROM meta"))
        if meta.get("format") != FORMAT:
            raise FormatError(
                f"cache '{self.path}' holds format {meta.get('format')!r}, not {FORMAT!r}; "
                "pass a new cache= file"
            )
        if meta.get("version") != str(VERSION):
            raise FormatError(
                f"cache '{self.path}' was written by format version {meta.get('version')}, this "
                f"is version {VERSION}; delete it to rebuild"
            )
        missing = {"shapes", "matches", "energies"} - tables
        if missing:
            raise FormatError(f"cache '{self.path}' lacks tables {sorted(missing)}: it is damaged")
        _journal(db)
        if "graphs" not in tables:
            try:
                with db:
                    db.executescript(_GRAPHS)
            except sqlite3.OperationalError:
                pass  # a read-only cache: graphs are rebuilt from the matches each time
        return db

    def close(self):
        self.db.close()

    def __len__(self):
        return len(self._hashes)

    def _write(self, sql, rows):
        try:
            with self.db:
                self.db.executemany(sql, rows)
        except sqlite3.OperationalError as exc:
            # A full disk, a read-only file or a lock: the transaction is rolled
            # back, everything committed before it stays.
            text = str(exc).lower()
            if "readonly" in text or "read-only" in text:
                advice = (
                    "the cache is read-only: it still answers what it holds, but new work "
                    "needs a writable cache (make it writable, or copy it and pass the copy)"
                )
            elif "locked" in text or "busy" in text:
                advice = (
                    f"another process has held the cache for over {LOCK_WAIT:g} s; "
                    "wait for it to finish and run again"
                )
            else:
                advice = "free some space and run again to continue"
            raise SketchSoupError(
                f"could not write to cache '{self.path}': {exc}; what was written before is "
                f"kept; {advice}"
            ) from None

    def _read(self, sql, args=()):
        try:
            return self.db.execute(sql, args).fetchall()
        except sqlite3.DatabaseError as exc:
            raise FormatError(f"cache '{self.path}' is damaged ({exc}); delete it") from None

    # -- shapes -------------------------------------------------------------------------

    def open_images(self, files):
        """Hash the image files and read the shapes already stored for them.

        Returns
        -------
        list of int
            Positions in ``files`` whose shape is still to be computed, one
            per distinct content (in content-hash order), for
            :func:`shape_row` and :meth:`put_shapes`.
        """
        self._files = [_file_hash(p) for p in files]
        hashes = sorted(set(self._files))
        key, m = self._keys["shapes"], self.settings["M"]
        nbins = self.settings["n_dist"] * self.settings["n_theta"]
        for s in range(0, len(hashes), 500):
            chunk = hashes[s : s + 500]
            marks = ",".join("?" * len(chunk))
            for row in self._read(
                f"SELECT * FROM shapes WHERE params = ? AND hash IN ({marks})", [key, *chunk]
            ):
                self._rows[row[0]] = self._decode_shape(row, m, nbins)
        first = {}
        for k, h in enumerate(self._files):
            first.setdefault(h, k)
        return [first[h] for h in hashes if h not in self._rows]

    def put_shapes(self, rows):
        """Store the rows of :func:`shape_row` and :func:`failed_row` (one transaction)."""
        out = []
        for r in rows:
            h = self._files[r["position"]]
            if r["ok"]:
                blobs = [
                    np.ascontiguousarray(r[k], dt).tobytes()
                    for k, dt in (
                        ("contour", "<f8"),
                        ("counts", "u1"),
                        ("reflected", "u1"),
                        ("global", "<f8"),
                    )
                ]
                height, width = r["shape"]
                out.append(
                    (h, self._keys["shapes"], 1, None, height, width, r["mean_distance"])
                    + (*blobs, _crc(*blobs))
                )
            else:
                out.append((h, self._keys["shapes"], 0, r["reason"], *[None] * 7, 0))
        self._write("INSERT OR REPLACE INTO shapes VALUES (?,?,?,?,?,?,?,?,?,?,?,?)", out)
        for r in rows:
            self._rows[self._files[r["position"]]] = {
                k: v for k, v in r.items() if k != "position"
            }

    def unusable(self):
        """{file position: reason} of the opened images whose foreground could not be found."""
        return {
            k: self._rows[h]["reason"]
            for k, h in enumerate(self._files)
            if not self._rows[h]["ok"]
        }

    def select(self, positions):
        """Make the opened files at ``positions`` the images: index i is ``positions[i]``."""
        self._hashes = [self._files[k] for k in positions]
        self._where = {}
        for i, h in enumerate(self._hashes):
            self._where.setdefault(h, []).append(i)
        rank = np.empty(len(self._hashes), np.int64)
        # A stable sort: identical images keep their index order.
        rank[sorted(range(len(self._hashes)), key=self._hashes.__getitem__)] = np.arange(
            len(self._hashes)
        )
        self.order = rank

    def _decode_shape(self, row, M, nbins):
        h, _, ok, reason, height, width, mean, contour, counts, reflected, glob, crc = row
        if not ok:
            return {"ok": False, "reason": reason}
        sizes = (M * 16, M * nbins, M * nbins)
        if _crc(contour, counts, reflected, glob) != crc or any(
            len(b) != s for b, s in zip((contour, counts, reflected), sizes, strict=True)
        ):
            raise FormatError(
                f"cache '{self.path}': the stored shape of image hash {h[:12]} is damaged "
                "(checksum mismatch); delete the cache to rebuild"
            )
        return {
            "ok": True,
            "shape": (height, width),
            "mean_distance": mean,
            "contour": np.frombuffer(contour, "<f8").reshape(M, 2).copy(),
            "counts": np.frombuffer(counts, "u1").reshape(M, nbins),
            "reflected": np.frombuffer(reflected, "u1").reshape(M, nbins),
            "global": np.frombuffer(glob, "<f8").copy(),
        }

    def descriptor(self, i):
        """The descriptor of image i (a :class:`StoredDescriptor`), decoded from its counts."""
        row, s = self._rows[self._hashes[i]], self.settings
        return _decode(
            s["kind"],
            row["counts"],
            row["reflected"],
            row["contour"],
            row["mean_distance"],
            (s["n_dist"], s["n_theta"], s["log_base"]),
        )

    def descriptors(self):
        """The descriptor of every image, in index order (decoded anew at each call)."""
        return [self.descriptor(i) for i in range(len(self))]

    def contours(self):
        """The (M, 2) contour of every image, in index order."""
        return [self._rows[h]["contour"] for h in self._hashes]

    def global_descriptors(self):
        """(n, G) global descriptors of the images, as computed from the exact histograms."""
        return np.stack([self._rows[h]["global"] for h in self._hashes])

    # -- matches ------------------------------------------------------------------------

    def _pairs_of(self, a, b):
        """Index pairs (i, j), i before j in :attr:`order`, of the images with hashes a <= b."""
        if a == b:
            same = self._where.get(a, [])
            return [(i, j) for x, i in enumerate(same) for j in same[x + 1 :]]
        return [(i, j) for i in self._where.get(a, []) for j in self._where.get(b, [])]

    def match_distances(self):
        """{(i, j): distance} of every stored match of two images, i before j in :attr:`order`."""
        out = {}
        for a, b, d in self._read(
            "SELECT a, b, distance FROM matches WHERE params = ?", (self._keys["matches"],)
        ):
            for pair in self._pairs_of(a, b):
                out[pair] = d
        return out

    def put_matches(self, rows):
        """Store (i, j, distance, matched points (K, 2) on i, j), i before j in :attr:`order`."""
        out = []
        for i, j, dist, pairs in rows:
            blob = np.ascontiguousarray(pairs, "<u2").tobytes()
            a, b = self._hashes[i], self._hashes[j]
            out.append((a, b, self._keys["matches"], float(dist), blob, _crc(blob)))
        self._write("INSERT OR REPLACE INTO matches VALUES (?,?,?,?,?,?)", out)

    def correspondences(self, pairs):
        """{(i, j): (K, 2) int64} stored matched points (index on i, index on j), sorted along i.

        Either orientation may be asked for: a match kept the other way
        round is read from j to i.
        """
        pairs = [(int(i), int(j)) for i, j in pairs]
        keys = {tuple(sorted((self._hashes[i], self._hashes[j]))) for i, j in pairs}
        stored = {}
        for a, b, blob, crc in self._read(
            "SELECT a, b, pairs, crc FROM matches WHERE params = ?", (self._keys["matches"],)
        ):
            if (a, b) not in keys:
                continue
            if _crc(blob) != crc or len(blob) % 4:
                raise FormatError(
                    f"cache '{self.path}': the stored match {a[:12]}-{b[:12]} is damaged "
                    "(checksum mismatch); delete the cache to rebuild"
                )
            stored[a, b] = np.frombuffer(blob, "<u2").reshape(-1, 2).astype(np.int64)
        out = {}
        for i, j in pairs:
            a, b = self._hashes[i], self._hashes[j]
            if a <= b:
                out[i, j] = np.ascontiguousarray(stored[a, b])
            else:
                p = stored[b, a][:, ::-1]
                out[i, j] = np.ascontiguousarray(p[np.argsort(p[:, 0], kind="stable")])
        return out

    # -- graphs -------------------------------------------------------------------------

    def _graph_key(self, k, candidates):
        return params_key(
            {
                "match": self._keys["matches"],
                "k": k,
                "candidates": min(candidates, len(self) - 1),
                "prefilter": PREFILTER,
                "images": hashlib.sha1(",".join(self._hashes).encode()).hexdigest(),
            }
        )

    def put_graph(self, k, candidates, pairs, edges, distances):
        """Keep a built graph: (E, 2) image indices, (E,) distances, the candidate pair count."""
        e = np.ascontiguousarray(edges, "<i4").tobytes()
        d = np.ascontiguousarray(distances, "<f8").tobytes()
        try:
            self._write(
                "INSERT OR REPLACE INTO graphs VALUES (?,?,?,?,?)",
                [(self._graph_key(k, candidates), int(pairs), e, d, _crc(e, d))],
            )
        except SketchSoupError:
            pass  # not kept: the next build recomputes it from the stored matches

    def get_graph(self, k, candidates):
        """(pairs, edges, distances) of the graph kept for these images and settings, or None."""
        try:
            rows = self.db.execute(
                "SELECT pairs, edges, distances, crc FROM graphs WHERE key = ?",
                (self._graph_key(k, candidates),),
            ).fetchall()
        except sqlite3.OperationalError:
            return None  # an old read-only cache without the table
        if not rows:
            return None
        pairs, e, d, crc = rows[0]
        if _crc(e, d) != crc or len(e) % 8 or len(e) // 8 != len(d) // 8:
            raise FormatError(
                f"cache '{self.path}': a stored graph is damaged (checksum mismatch); delete "
                "the cache to rebuild"
            )
        return pairs, np.frombuffer(e, "<i4").reshape(-1, 2), np.frombuffer(d, "<f8")

    # -- triplet energies ---------------------------------------------------------------

    def put_energies(self, rows):
        """Store (middle, neighbours, energies (D (D - 1) / 2,)) per middle image."""
        out = []
        for middle, neighbours, energies in rows:
            blob = np.ascontiguousarray(energies, "<f8").tobytes()
            names = ",".join(self._hashes[v] for v in neighbours)
            out.append((self._hashes[middle], self._keys["energies"], names, blob, _crc(blob)))
        self._write("INSERT OR REPLACE INTO energies VALUES (?,?,?,?,?)", out)

    def get_energies(self, neighbours):
        """{middle: energies} stored for these middles with exactly these neighbours, in order.

        Parameters
        ----------
        neighbours : dict
            {middle index: sequence of neighbour indices}.
        """
        stored = {}
        for middle, names, blob, crc in self._read(
            "SELECT middle, neighbours, energies, crc FROM energies WHERE params = ?",
            (self._keys["energies"],),
        ):
            if _crc(blob) != crc or len(blob) % 8:
                raise FormatError(
                    f"cache '{self.path}': the stored triplet energies of {middle[:12]} are "
                    "damaged (checksum mismatch); delete the cache to rebuild"
                )
            stored[middle] = (tuple(names.split(",")), np.frombuffer(blob, "<f8"))
        out = {}
        for b, nbrs in neighbours.items():
            hit = stored.get(self._hashes[b])
            d = len(nbrs)
            if (
                hit is not None
                and hit[0] == tuple(self._hashes[v] for v in nbrs)
                and len(hit[1]) == d * (d - 1) // 2
            ):
                out[b] = hit[1]
        return out

    def size_bytes(self):
        """Bytes on disk: the database and its write-ahead log."""
        if self.path is None:
            return 0
        wal = self.path.with_name(self.path.name + "-wal")
        return self.path.stat().st_size + (wal.stat().st_size if wal.exists() else 0)
