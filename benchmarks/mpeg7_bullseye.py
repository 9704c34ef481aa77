"""MPEG-7 CE-Shape-1 bullseye score and matching throughput of sketchsoup_nb.shape.

For each of the shapes, count the same-class shapes among its 40 nearest
(itself included) by shape distance; the score is the total over 20 x the
number of shapes. Published (Ling and Jacobs, PAMI 2007): shape context
76.51 %, inner-distance shape context with DP 85.40 %. Beside it, the
throughput of ``distances`` and of OpenCV's ShapeContextDistanceExtractor
on the same contours, timed in the same run.

    python benchmarks/mpeg7_bullseye.py                 # all 70 classes, IDSC and SC
    python benchmarks/mpeg7_bullseye.py --classes 12    # the first 12 classes (alphabetical)

The table is printed and, with ``--write``, appended to benchmarks/RESULTS.md.
"""

import argparse
import datetime
import os
import statistics
import sys
import time
from pathlib import Path

import cv2
import numpy as np
from joblib import Parallel, delayed, effective_n_jobs

import sketchsoup_nb.shape as shape
from sketchsoup_nb.io import list_images, read_image

ROOT = Path(__file__).resolve().parents[1]
DEFAULT_DATA = ROOT.parent / "shared" / "data" / "mpeg7_ce_shape1"


def load(folder, classes):
    files = list_images(folder)
    label = [f.stem.rsplit("-", 1)[0] for f in files]
    names = sorted(set(label), key=str.lower)
    if classes:
        names = names[:classes]
    keep = [k for k, c in enumerate(label) if c in names]
    return [files[k] for k in keep], np.array([names.index(label[k]) for k in keep]), names


def describe_file(path, kinds, M, n_dist=5):
    image = read_image(path, mode="grey")
    xy = shape.contour(image, M)
    mask = shape.foreground_mask(image)
    out = {}
    for kind in kinds:
        base, _, bins = kind.partition("-")
        t0 = time.perf_counter()
        out[kind] = shape.descriptor(xy, mask, kind=base, n_dist=n_dist, soft=bins == "soft")
        out[kind + "_seconds"] = time.perf_counter() - t0
    return xy, out


def _label(kind):
    base, _, bins = kind.partition("-")
    return base.upper() + (" (soft bins)" if bins == "soft" else "")


def bullseye(dist, labels, top=40):
    order = np.argsort(dist, axis=1, kind="stable")[:, :top]
    hits = (labels[order] == labels[:, None]).sum()
    per_class = np.bincount(labels)
    return 100.0 * hits / float((per_class[labels]).sum())


def nearest_neighbour(dist, labels):
    d = dist.copy()
    np.fill_diagonal(d, np.inf)
    return 100.0 * float((labels[d.argmin(axis=1)] == labels).mean())


def _opencv_chunk(contours, pairs):
    extractor = cv2.createShapeContextDistanceExtractor()
    t0 = time.perf_counter()
    for a, b in pairs:
        extractor.computeDistance(contours[a], contours[b])
    return time.perf_counter() - t0, len(pairs)


def opencv_rate(contours, pairs, n_jobs):
    """Pairs per second of cv2.ShapeContextDistanceExtractor over n_jobs processes."""
    cv_contours = [c.astype(np.float32).reshape(-1, 1, 2) for c in contours]
    chunks = np.array_split(pairs, n_jobs)
    t0 = time.perf_counter()
    if n_jobs == 1:
        _opencv_chunk(cv_contours, chunks[0])
    else:
        Parallel(n_jobs=n_jobs, backend="loky")(
            delayed(_opencv_chunk)(cv_contours, c) for c in chunks
        )
    return len(pairs) / (time.perf_counter() - t0)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", default=str(DEFAULT_DATA))
    parser.add_argument("--classes", type=int, default=0, help="first N classes only (0: all)")
    parser.add_argument(
        "--kinds",
        default="idsc,sc",
        help="comma-separated: idsc, sc, and idsc-soft, sc-soft for bilinear (soft) bins",
    )
    parser.add_argument("--M", type=int, default=100)
    parser.add_argument("--n-jobs", type=int, default=-1)
    parser.add_argument("--n-dist", type=int, default=5, help="distance bins (Ling's demo: 5)")
    parser.add_argument("--occlusion", type=float, default=shape.OCCLUSION)
    parser.add_argument("--mirror", action="store_true", help="also match mirror images")
    parser.add_argument("--opencv-pairs", type=int, default=300)
    parser.add_argument("--single-core-pairs", type=int, default=20_000)
    parser.add_argument("--write", action="store_true", help="append to benchmarks/RESULTS.md")
    args = parser.parse_args(argv)
    kinds = args.kinds.split(",")
    unknown = set(kinds) - {"idsc", "sc", "idsc-soft", "sc-soft"}
    if unknown:
        parser.error(f"unknown --kinds {', '.join(sorted(unknown))}")
    workers = effective_n_jobs(args.n_jobs)
    command = "python benchmarks/mpeg7_bullseye.py " + " ".join(argv or sys.argv[1:])

    files, labels, names = load(args.data, args.classes)
    n = len(files)
    more = ", ..." if len(names) > 12 else ""
    print(f"{n} shapes, {len(names)} classes ({', '.join(names[:12])}{more})")

    t0 = time.perf_counter()
    described = Parallel(n_jobs=workers, backend="loky")(
        delayed(describe_file)(f, kinds, args.M, args.n_dist) for f in files
    )
    describe_wall = time.perf_counter() - t0
    contours = [c for c, _ in described]
    pairs = np.column_stack(np.triu_indices(n, 1))

    options = dict(n_jobs=args.n_jobs, mirror=args.mirror, occlusion=args.occlusion)
    rows = []
    rng = np.random.default_rng(0)
    for kind in kinds:
        descs = [d[kind] for _, d in described]
        per_desc = statistics.median(d[kind + "_seconds"] for _, d in described)
        shape.distances(descs[:2], n_jobs=1)  # load the compiled kernels before timing
        t0 = time.perf_counter()
        values = shape.distances(descs, pairs, **options)
        wall = time.perf_counter() - t0
        dist = np.zeros((n, n))
        dist[pairs[:, 0], pairs[:, 1]] = values
        dist += dist.T
        sample = pairs[
            rng.choice(len(pairs), min(len(pairs), args.single_core_pairs), replace=False)
        ]
        t1 = time.perf_counter()
        shape.distances(descs, sample, **{**options, "n_jobs": 1})
        single = len(sample) / (time.perf_counter() - t1)
        rows.append(
            dict(
                kind=kind,
                bullseye=bullseye(dist, labels),
                nn=nearest_neighbour(dist, labels),
                pairs=len(pairs),
                wall=wall,
                rate=len(pairs) / wall,
                single=single,
                per_desc=per_desc,
            )
        )
        print(
            f"  {kind}: bullseye {rows[-1]['bullseye']:.2f} %, {wall:.1f} s for {len(pairs)} pairs"
        )

    cv_pairs = pairs[rng.choice(len(pairs), min(len(pairs), args.opencv_pairs), replace=False)]
    if len(cv_pairs):
        cv_rate = opencv_rate(contours, cv_pairs, workers)
        cv_single = opencv_rate(contours, cv_pairs[: max(1, len(cv_pairs) // 3)], 1)

    date = datetime.date.today().isoformat()
    lines = [
        f"## MPEG-7 bullseye, {len(names)} classes ({n} shapes), M={args.M}, "
        f"{args.n_dist}x12 bins, occlusion {args.occlusion:g}, mirror {args.mirror}",
        "",
        f"Command: `{command.strip()}` ({workers} workers, {os.cpu_count()} cores), {date}.",
        "",
        "| method | bullseye % | 1-NN % | pairs | wall s | pairs/s | pairs/s 1 core "
        "| ms/descriptor (median) |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| sketchsoup_nb {_label(r['kind'])} + DP | {r['bullseye']:.2f} | {r['nn']:.1f} "
            f"| {r['pairs']} | {r['wall']:.1f} | {r['rate']:.0f} | {r['single']:.0f} "
            f"| {1e3 * r['per_desc']:.1f} |"
        )
    ratio = "OpenCV not run (--opencv-pairs 0)."
    if len(cv_pairs):
        lines.append(
            f"| OpenCV ShapeContextDistanceExtractor ({len(cv_pairs)}-pair sample) | - | - "
            f"| {len(cv_pairs)} | - | {cv_rate:.1f} | {cv_single:.1f} | - |"
        )
        ratio = (
            "Throughput ratio (sketchsoup_nb / OpenCV, same contours, same run, "
            f"{workers} workers): "
            + ", ".join(f"{_label(r['kind'])} {r['rate'] / cv_rate:.0f}x" for r in rows)
            + "."
        )
    lines += [
        "",
        f"{ratio} Descriptors for all shapes: {describe_wall:.1f} s wall.",
        "Published (Ling and Jacobs, PAMI 2007, all 70 classes): SC 76.51 %, IDSC + DP 85.40 %. "
        "Ling's code at its demo settings on 12 classes (issue 5): 90.96 %.",
        "",
    ]
    text = "\n".join(lines)
    print()
    print(text)
    if args.write:
        results = ROOT / "benchmarks" / "RESULTS.md"
        header = "" if results.exists() else "# Benchmark results\n\n"
        with results.open("a") as fh:
            fh.write(header + text + "\n")
    return rows


if __name__ == "__main__":
    main()
