"""De-wobbling that keeps shapes whole (issue 15): mask IoU, warp stretch, energy per stage.

For each data set (the Weizmann horses on white and the UCI leaves) a random
subset of ``--subset`` images becomes a Collection (graph k = 10) and each
test sequence is the smooth path between a random source and target with at
least 4 images, exactly as in ``benchmarks/sequences.py``. Each sequence goes
through ``coll.sequence(ids)`` twice: with the code of this tree ("new") and
with the baseline commit 415b40a checked out at ``--baseline`` ("old", the
similarity MLS warp of each inner image from its contour to the tracked
contour; "new" bounds that warp, see ``Sequence.dewobble``). Each runs in a
child process with its own ``PYTHONPATH`` (two versions of one package cannot
share a process); both measure with the code
below, on the arguments the de-wobbling passed to ``_wobble.mls_warp``:

- IoU of each de-wobbled inner mask with its aligned mask;
- stretch: the largest ``max(s1, 1 / s2)`` over the grid cells of the inverse
  MLS map that touch the de-wobbled shape, ``s1 >= s2`` the singular values of
  the map's Jacobian on the cell (the same for the forward map);
- the mean smoothness energy (eq. 5) of the raw, aligned and de-wobbled stages.

Prints per data set the median and worst IoU and stretch and the median
energies, old and new, with the ratio; ``--write`` puts the table in
benchmarks/RESULTS.md (section "de-wobble (issue 15)") and the junction frames
(the de-wobbled images) of the worst horse sequence, old over new, in
benchmarks/dewobble_horses.png.

    python benchmarks/dewobble.py [--pairs 20] [--subset 150] [--seed 0] [--write]
"""

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT.parent / "shared" / "data"
SETS = {
    "horses": DATA / "weizmann_horses" / "fg_white",
    "leaves": DATA / "leaves_uci100",
}
BASELINE = "/work/baseline_dw"


def iou(a, b):
    union = np.logical_or(a, b).sum()
    return float(np.logical_and(a, b).sum() / union) if union else 1.0


def stretch(wobble, shape, mask, source, target, kind, grid):
    """Largest max(s1, 1/s2) of the inverse MLS map's Jacobian over the cells touching ``mask``."""
    h, w = shape
    ny, nx = -(-(h - 1) // grid) + 1, -(-(w - 1) // grid) + 1
    gy, gx = np.linspace(0, h - 1, ny), np.linspace(0, w - 1, nx)
    xx, yy = np.meshgrid(gx, gy)
    pts = np.column_stack([xx.ravel(), yy.ravel()])
    back = wobble.mls_map(pts, target, source, kind=kind).reshape(ny, nx, 2)
    dx = (back[:-1, 1:] - back[:-1, :-1] + back[1:, 1:] - back[1:, :-1]) / (2 * (gx[1] - gx[0]))
    dy = (back[1:, :-1] - back[:-1, :-1] + back[1:, 1:] - back[:-1, 1:]) / (2 * (gy[1] - gy[0]))
    jac = np.stack([dx, dy], axis=-1)  # (ny-1, nx-1, 2 [x, y of the map], 2 [d/dx, d/dy])
    s = np.linalg.svd(jac, compute_uv=False)
    worst = np.maximum(s[..., 0], 1.0 / np.maximum(s[..., 1], 1e-12))
    ys, xs = np.nonzero(mask)
    cy = np.clip(np.searchsorted(gy, ys, side="right") - 1, 0, ny - 2)
    cx = np.clip(np.searchsorted(gx, xs, side="right") - 1, 0, nx - 2)
    return float(worst[cy, cx].max()) if len(ys) else 1.0


def worker(job, out):
    """Run coll.sequence on every path of ``job`` with the package on sys.path; save measures."""
    from sketchsoup_nb.collection import Collection, _wobble

    calls = []
    original = _wobble.mls_warp

    def recording(image, source, target, **kw):
        if image.ndim == 3:  # the image's warp: one per inner image
            calls.append(
                (np.array(source), np.array(target), kw.get("kind", "similarity"), kw["grid"])
            )
        return original(image, source, target, **kw)

    _wobble.mls_warp = recording
    job = json.loads(Path(job).read_text())
    result = {}
    for name, spec in job.items():
        coll = Collection.from_folder(spec["folder"], cache=spec["cache"])
        rows = []
        for n, ids in enumerate(spec["paths"]):
            calls.clear()
            t0 = time.perf_counter()
            seq = coll.sequence(ids)
            seconds = time.perf_counter() - t0
            al, dw = seq.stages["aligned"], seq.stages["dewobbled"]
            ious, stretches = [], []
            for k in range(1, len(ids) - 1):
                src, tgt, kind, grid = calls[k - 1]
                ious.append(iou(dw.masks[k], al.masks[k]))
                stretches.append(
                    stretch(_wobble, dw.masks[k].shape, dw.masks[k], src, tgt, kind, grid)
                )
            row = {
                "n": len(ids),
                "s": seconds,
                "iou": ious,
                "stretch": stretches,
                "energy": [seq.energy(s) for s in ("raw", "aligned", "dewobbled")],
            }
            if hasattr(seq, "dewobble_report"):
                rep = seq.dewobble_report()
                row["report_iou"] = rep["iou"].tolist()
                row["report_stretch"] = rep["stretch"].tolist()
            np.savez_compressed(
                Path(out).with_suffix(f".{name}{n}.npz"),
                dewobbled=np.stack(dw.images),
                aligned=np.stack(al.images),
            )
            rows.append(row)
            print(
                f"{name} #{n} ({len(ids)}): IoU min {min(ious):.3f} stretch max "
                f"{max(stretches):.2f} energy {row['energy'][1]:.2f} -> {row['energy'][2]:.2f}",
                flush=True,
            )
        coll.close()
        result[name] = rows
    Path(out).write_text(json.dumps(result))


def _paths(args, tmp):
    """The collections (built and cached once) and the random smooth paths of each data set."""
    sys.path.insert(0, str(ROOT / "benchmarks"))
    from sequences import _collection, _pairs

    rng = np.random.default_rng(args.seed)
    job = {}
    for name, folder in SETS.items():
        coll, _ = _collection(folder, args.subset, rng, args.cache)
        paths = _pairs(coll, rng, args.pairs)
        folder = Path(args.cache) / f"{folder.parent.name}_{folder.name}_{len(coll)}"
        job[name] = {
            "folder": str(folder),
            "cache": str(folder / "cache.sqlite"),
            "paths": [list(p) for p in paths],
        }
        coll.close()
    path = Path(tmp) / "job.json"
    path.write_text(json.dumps(job))
    return path


def _run(tag, pythonpath, job, tmp):
    out = Path(tmp) / f"{tag}.json"
    env = dict(os.environ, PYTHONPATH=pythonpath)
    subprocess.run(
        [sys.executable, __file__, "--worker", str(job), str(out)], env=env, check=True, cwd=tmp
    )
    return json.loads(out.read_text()), out


def _picture(old_out, new_out, name, n, path):
    """Old over new de-wobbled images (the junction frames) of one sequence, aligned on top."""
    from sketchsoup_nb import io

    old = np.load(old_out.with_suffix(f".{name}{n}.npz"))
    new = np.load(new_out.with_suffix(f".{name}{n}.npz"))
    rows = [old["aligned"], old["dewobbled"], new["dewobbled"]]
    # Cropped to what is not background (white) in any of them, plus a margin.
    ink = np.any(np.concatenate(rows) < 235, axis=(0, 3))
    ys, xs = np.nonzero(ink)
    y0, y1 = max(ys.min() - 4, 0), ys.max() + 5
    x0, x1 = max(xs.min() - 4, 0), xs.max() + 5
    images = [im[y0:y1, x0:x1] for row in rows for im in row]
    tags = ("aligned", "old de-wobbled", "new de-wobbled")
    labels = [f"{tag} {k}" for tag in tags for k in range(len(rows[0]))]
    sheet = io.contact_sheet(images, columns=len(rows[0]), labels=labels, cell=140)
    io.save_image(path, sheet)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--pairs", type=int, default=20)
    ap.add_argument("--subset", type=int, default=150)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--cache", default="/tmp/sketchsoup_dewobble_bench")
    ap.add_argument("--baseline", default=BASELINE)
    ap.add_argument("--worker", nargs=2, help=argparse.SUPPRESS)
    ap.add_argument("--write", action="store_true")
    args = ap.parse_args(argv)
    if args.worker:
        worker(*args.worker)
        return 0
    tmp = tempfile.mkdtemp(prefix="dewobble_bench_")
    job = _paths(args, tmp)
    old, old_out = _run("old", args.baseline, job, tmp)
    new, new_out = _run("new", str(ROOT), job, tmp)

    def flat(rows, key):
        return np.concatenate([r[key] for r in rows])

    lines = [
        "## de-wobble (issue 15)",
        "",
        f"Per data set, a random subset of {args.subset} images becomes a Collection (graph "
        f"k = 10) and {args.pairs} smooth paths of at least 4 images between random pairs are "
        "run through `coll.sequence(ids)` (M = 100, 10 filter passes), old = commit 415b40a "
        "(similarity MLS to the tracked contour), new = this tree (rigid MLS towards where the "
        "filter's first pass or all 10 take the contour, scaled down to stretch <= 1.5 and IoU "
        ">= 0.95 per image, each image taking the fraction 0, 1/4, ..., 1 of these moves that "
        "makes eq. 5 lowest, the correspondences carried through the warps). "
        "IoU: each de-wobbled inner mask against its aligned mask, median and worst over all "
        "inner images. Stretch: "
        "largest max(s1, 1/s2) of the singular values of the warp's Jacobian over the grid "
        "cells touching the de-wobbled shape, median and worst over inner images. Energy: "
        "mean eq. 5 over the contour trajectories (px^2), median over sequences; 'drops' "
        "counts the sequences where de-wobbled < aligned. Targets: IoU >= 0.95, stretch <= "
        "1.5, energy drops. 's per sequence': `coll.sequence(ids)` (all stages), median.",
        "",
        "| data | code | IoU median | IoU worst | stretch median | stretch worst | "
        "energy raw | aligned | de-wobbled | de-wobbled / aligned (median) | drops | "
        "s per sequence |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    worst_seq = {}
    for name in SETS:
        seconds = {}
        for tag, res in (("old", old), ("new", new)):
            rows = res[name]
            i, s = flat(rows, "iou"), flat(rows, "stretch")
            e = np.array([r["energy"] for r in rows])
            drops = int((e[:, 2] < e[:, 1]).sum())
            seconds[tag] = np.median([r["s"] for r in rows])
            lines.append(
                f"| {name} | {tag} | {np.median(i):.4f} | {i.min():.4f} | {np.median(s):.2f} | "
                f"{s.max():.4g} | {np.median(e[:, 0]):.1f} | {np.median(e[:, 1]):.1f} | "
                f"{np.median(e[:, 2]):.1f} | {np.median(e[:, 2] / e[:, 1]):.3f} | "
                f"{drops}/{len(rows)} | {seconds[tag]:.2f} |"
            )
            if tag == "old":
                worst_seq[name] = int(np.argmin([min(r["iou"]) for r in rows]))
        o = np.array([min(r["iou"]) for r in old[name]])
        n_ = np.array([min(r["iou"]) for r in new[name]])
        lines.append(
            f"| {name} | new / old | worst IoU of a sequence: {np.median(n_ / o):.2f} "
            f"(median) | | | | | | | | | {seconds['new'] / seconds['old']:.2f} |"
        )
    mismatch = max(
        (
            max(abs(a - b) for a, b in zip(r["iou"], r["report_iou"][1:-1], strict=True))
            for rows in new.values()
            for r in rows
            if "report_iou" in r
        ),
        default=float("nan"),
    )
    lines += [
        "",
        f"`Sequence.dewobble_report()` agrees with these IoUs to {mismatch:.1e}. The worst "
        f"horse sequence of the old code (#{worst_seq['horses']}): aligned, old de-wobbled, new "
        "de-wobbled images in benchmarks/dewobble_horses.png.",
    ]
    cmd = " ".join(["python benchmarks/dewobble.py", *(argv or sys.argv[1:])])
    lines += ["", f"Reproduce: `PYTHONPATH=$PWD {cmd}`"]
    text = "\n".join(lines)
    print(text)
    pic = ROOT / "benchmarks" / "dewobble_horses.png" if args.write else Path(tmp) / "horses.png"
    _picture(old_out, new_out, "horses", worst_seq["horses"], pic)
    print(f"picture: {pic}")
    if args.write:
        sys.path.insert(0, str(ROOT / "benchmarks"))
        from registration import _write_section

        _write_section(ROOT / "benchmarks" / "RESULTS.md", "de-wobble (issue 15)", text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
