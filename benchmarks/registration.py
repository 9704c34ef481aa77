"""Registration error of ``ss.register`` beside identity, ECC affine and DIS optical flow.

Cases (issue 3):
  (a) generated multi-view sketches (mug, car, lamp), error at the true
      correspondences of every ordered pair of views;
  (b) real shoe sketches from ../shared/data/qmul_shoe_sketches deformed by
      known smooth warps of up to 6 % and 10 % of the image size, with strokes
      erased and hatching added, error at the ink pixels of the original;
  (c) case (b) at 10 % with 4 correspondences given, as a user would click,
      also pair by pair beside the affine map of the 4 clicks alone.
Then time and peak memory: 8 sketches of 256 px, 10 of 512 px.

    python benchmarks/registration.py [--shoes 10] [--click-shoes 30] [--quick]

Prints a table and writes it to benchmarks/RESULTS.md (section "registration").
"""

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

import cv2
import numpy as np

import sketchsoup_nb as ss
from sketchsoup_nb.datasets import deformed_pair, synthetic_sketches

ROOT = Path(__file__).resolve().parents[1]
SHOES = ROOT.parent / "shared" / "data" / "qmul_shoe_sketches"


# -- baselines: each returns the forward displacement field of a -> b ----------------------------


def identity(a, b):
    return np.zeros(a.shape + (2,), np.float32)


def ecc_affine(a, b):
    warp = np.eye(2, 3, dtype=np.float32)
    crit = (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, 200, 1e-5)
    try:
        # input(W x) ~ template(x): template a, input b gives x_a -> W x_a in b.
        _, warp = cv2.findTransformECC(
            a.astype(np.float32), b.astype(np.float32), warp, cv2.MOTION_AFFINE, crit, None, 5
        )
    except cv2.error:
        pass
    h, w = a.shape
    ys, xs = np.mgrid[0:h, 0:w].astype(np.float32)
    fx = warp[0, 0] * xs + warp[0, 1] * ys + warp[0, 2] - xs
    fy = warp[1, 0] * xs + warp[1, 1] * ys + warp[1, 2] - ys
    return np.stack([fx, fy], -1)


_DIS = cv2.DISOpticalFlow_create(cv2.DISOPTICAL_FLOW_PRESET_MEDIUM)


def dis_flow(a, b):
    return _DIS.calc((a * 255).astype(np.uint8), (b * 255).astype(np.uint8), None)


BASELINES = {"identity": identity, "ECC affine": ecc_affine, "DIS optical flow": dis_flow}


# -- cases ---------------------------------------------------------------------------------


def case_multiview(kinds, size=256, views=6):
    rows = {}
    for kind in kinds:
        data = synthetic_sketches(kind, views=views, seed=0, size=size)
        t0 = time.perf_counter()
        space = ss.register(data.images)
        seconds = time.perf_counter() - t0
        errs = {"ours": data.registration_error(space)}
        for name, fn in BASELINES.items():
            errs[name] = data.registration_error(
                lambda i, j, fn=fn, im=data.images: fn(im[i], im[j])
            )
        rows[kind] = (errs, seconds)
    return rows


def _shoe_pairs(n, amplitude):
    files = ss.io.list_images(SHOES)[:n]
    return [
        deformed_pair(ss.read_image(f, mode="grey"), amplitude, seed=k)
        for k, f in enumerate(files)
    ]


def clicks_affine(clicks, shape):
    """The displacement field of the least-squares affine map of the clicks alone."""
    c = np.asarray(clicks, np.float64)
    m = np.linalg.lstsq(np.c_[c[:, :2], np.ones(len(c))], c[:, 2:], rcond=None)[0]
    h, w = shape
    ys, xs = np.mgrid[0:h, 0:w].astype(np.float64)
    grid = np.stack([xs, ys], -1)
    return (grid @ m[:2] + m[2] - grid).astype(np.float32)


def case_deformed(n, amplitude, *, clicks=0):
    """Median errors and seconds over n shoe pairs, and the per-pair errors.

    With clicks, the per-pair errors include "clicks' affine fit".
    """
    names = ["ours", *BASELINES] + (["clicks' affine fit"] if clicks else [])
    errs = {name: [] for name in names}
    seconds = []
    for pair in _shoe_pairs(n, amplitude):
        corr = {(0, 1): pair.clicks(clicks)} if clicks else None
        t0 = time.perf_counter()
        space = ss.register([pair.original, pair.deformed], corr)
        seconds.append(time.perf_counter() - t0)
        errs["ours"].append(pair.registration_error(space.warp_field(0, 1)))
        for name, fn in BASELINES.items():
            errs[name].append(pair.registration_error(fn(pair.original, pair.deformed)))
        if clicks:
            field = clicks_affine(corr[(0, 1)], pair.original.shape)
            errs["clicks' affine fit"].append(pair.registration_error(field))
    medians = {k: float(np.median(v)) for k, v in errs.items()}
    return medians, float(np.median(seconds)), errs


def per_pair_table(errs):
    """Case (c) pair by pair: ours, the clicks' affine fit, DIS, and a summary."""
    ours, fit, dis = errs["ours"], errs["clicks' affine fit"], errs["DIS optical flow"]
    lines = ["| pair | ours | clicks' affine fit | DIS |", "|---|---|---|---|"]
    for k, row in enumerate(zip(ours, fit, dis, strict=True)):
        lines.append(f"| {k} | " + " | ".join(f"{e:.2f}" for e in row) + " |")
    below = sum(o < f for o, f in zip(ours, fit, strict=True))
    lines += [
        "",
        f"Ours below the clicks' affine fit on {below} of {len(ours)} pairs; "
        f"median of ours {np.median(ours):.2f} px (clicks' fit {np.median(fit):.2f}, "
        f"DIS {np.median(dis):.2f}).",
    ]
    return lines


def _timed_run(views, size):
    """Register `views` car views of `size` px in a fresh process; seconds and peak RSS."""
    code = (
        "import time, resource, json, sketchsoup_nb as ss\n"
        f"d = ss.datasets.synthetic_sketches('car', views={views}, seed=0, size={size})\n"
        "t = time.perf_counter(); ss.register(d.images); t = time.perf_counter() - t\n"
        "print(json.dumps([t, resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024]))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--shoes", type=int, default=10, help="deformed shoe pairs per case")
    ap.add_argument("--click-shoes", type=int, default=30, help="deformed shoe pairs for case (c)")
    ap.add_argument("--quick", action="store_true", help="fewer shoes, one multi-view kind")
    args = ap.parse_args(argv)
    n = 3 if args.quick else args.shoes
    n_click = 3 if args.quick else args.click_shoes
    kinds = ["car"] if args.quick else ["mug", "car", "lamp"]
    methods = ["ours", *BASELINES]
    lines = [
        "| case | " + " | ".join(methods) + " | ours / DIS | ours s/set |",
        "|---|" + "---|" * (len(methods) + 2),
    ]

    def row(name, errs, seconds):
        ratio = errs["ours"] / max(errs["DIS optical flow"], 1e-9)
        cells = " | ".join(f"{errs[m]:.2f}" for m in methods)
        lines.append(f"| {name} | {cells} | {ratio:.2f} | {seconds:.1f} |")
        print(lines[-1], flush=True)

    print("\n".join(lines), flush=True)
    for kind, (errs, seconds) in case_multiview(kinds).items():
        row(f"(a) {kind}, 6 views 256 px, all pairs", errs, seconds)
    pairs = []
    if SHOES.exists():
        for amp in (0.06, 0.10):
            errs, seconds, _ = case_deformed(n, amp)
            row(f"(b) {n} shoes, {amp:.0%} warp, automatic", errs, seconds)
        errs, seconds, per_pair = case_deformed(n_click, 0.10, clicks=4)
        row(f"(c) {n_click} shoes, 10% warp, 4 correspondences", errs, seconds)
        pairs = [
            "",
            "Case (c) per pair (shoe k of the folder, seed k), median end-point error in pixels:",
            "",
            *per_pair_table(per_pair),
        ]
        print("\n".join(pairs), flush=True)
    else:
        print(f"(b), (c) skipped: {SHOES} is absent")
    timing = []
    for views, size in ((8, 256), (10, 512)):
        seconds, peak_mb = _timed_run(views, size)
        timing.append(f"| {views} sketches of {size} px | {seconds:.1f} s | {peak_mb:.0f} MB |")
        print(timing[-1], flush=True)
    section = [
        "## registration",
        "",
        f"`python benchmarks/registration.py{' --quick' if args.quick else ''}` "
        f"({time.strftime('%Y-%m-%d')}, 2 cores). Median end-point error in pixels "
        "(median over pairs of the per-pair median; (a) at the true correspondences, "
        "(b, c) at the ink pixels of the original).",
        "",
        *lines,
        *pairs,
        "",
        "| registration | time | peak memory (RSS) |",
        "|---|---|---|",
        *timing,
        "",
    ]
    _write_section(ROOT / "benchmarks" / "RESULTS.md", "registration", "\n".join(section))
    return 0


def _write_section(path, name, text):
    """Replace the '## name' section of RESULTS.md where it is (or append it)."""
    old = path.read_text() if path.exists() else "# Benchmark results\n\n"
    parts = old.split("\n## ")
    head, sections = parts[0], parts[1:]
    body = (text[3:] if text.startswith("## ") else text).rstrip() + "\n"
    out = []
    for section in sections:
        if not section.startswith(name + "\n"):
            out.append(section)
        elif body not in out:
            out.append(body)
    if body not in out:
        out.append(body)
    path.write_text("\n## ".join([head.rstrip() + "\n", *out]).rstrip() + "\n")


if __name__ == "__main__":
    sys.exit(main())
