"""Time per interpolated frame beside the floor, and ghosting at k = 0 and k = 2.

Speed (issue 4): median time per frame of ``space.render`` (and with PNG
encoding, ``space.render_png``) for 3 contributing sketches at 256, 512 and
1024 px, beside the floor measured in the same run: three bare ``cv2.remap``
calls plus a weighted sum at that size (and the same plus one PNG encode).

Ghosting: on the generated multi-view sketches, the fraction of ink in the
blend at the midpoint of two views that lies more than 3 px (at 256 px) from
the true interpolated strokes (the midpoints of the projections of the same
3D edge points, known from the model), for k = 0 and k = 2.

    python benchmarks/render.py [--quick]
"""

import argparse
import sys
import time
from pathlib import Path

import cv2
import numpy as np

import sketchsoup_nb as ss
from sketchsoup_nb.datasets import synthetic_sketches
from sketchsoup_nb.sketch._blend import PNG_PARAMS

ROOT = Path(__file__).resolve().parents[1]


def median_ms(fn, repeat):
    fn()
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return 1000.0 * float(np.median(times))


def floor_fns(images):
    """Three bare remaps of the same sketches plus a weighted sum (and a PNG encode)."""
    rng = np.random.default_rng(0)
    imgs = [np.ascontiguousarray(im, np.float32) for im in images[:3]]
    size = imgs[0].shape[0]
    ys, xs = np.mgrid[0:size, 0:size].astype(np.float32)
    maps = [(xs + rng.random() * 3, ys + rng.random() * 3) for _ in range(3)]
    w = (0.5, 0.3, 0.2)

    def frame():
        out = np.zeros((size, size), np.float32)
        for im, (mx, my), c in zip(imgs, maps, w, strict=True):
            out += np.float32(c) * cv2.remap(im, mx, my, cv2.INTER_LINEAR)
        return out

    def frame_png():
        img = (frame() * 255).astype(np.uint8)
        return cv2.imencode(".png", img, PNG_PARAMS)[1]

    return frame, frame_png


def speed(sizes, repeat):
    rows = []
    for size in sizes:
        data = synthetic_sketches("car", views=4, seed=0, size=size)
        space = ss.register(data.images, iterations=1, refine=0)
        w = np.array([0.5, 0.3, 0.2, 0.0])
        space.render(w)  # precompute
        floor, floor_png = floor_fns(data.images)
        ours = median_ms(lambda w=w, s=space: s.render(w), repeat)
        ours_png = median_ms(lambda w=w, s=space: s.render_png(w), repeat)
        f = median_ms(floor, repeat)
        f_png = median_ms(floor_png, repeat)
        rows.append((size, ours, f, ours_png, f_png))
    return rows


def ghosting(kinds, size=256, pairs=((1, 2), (2, 3), (3, 4))):
    """Fraction of blend ink farther than 3 px from the true midpoint strokes."""
    out = {}
    for kind in kinds:
        data = synthetic_sketches(kind, views=6, seed=0, size=size)
        space = ss.register(data.images)
        fr = {
            (k, where, m): []
            for k in (0.0, 2.0)
            for where in ("mid", "off")
            for m in ("mass", "pixels")
        }
        for i, j in pairs:
            # Every model edge point drawn in both views (creases and the
            # silhouettes of smooth parts alike), halfway between its two
            # projections: the strokes an ideal interpolation draws.
            both = data.visible[i] & data.visible[j]
            mid = 0.5 * (data.points2d(i)[both] + data.points2d(j)[both])
            truth = np.full((size, size), 255, np.uint8)
            for x, y in np.rint(mid).astype(int):
                if 0 <= x < size and 0 <= y < size:
                    truth[y, x] = 0
            dist = cv2.distanceTransform(truth, cv2.DIST_L2, 5)
            far = dist > 3.0 * size / 256
            # At the exact midpoint the blending function must break a tie
            # (the first branch goes to one sketch, here the lower index);
            # "off" averages the two points 0.05 to either side, where it
            # does not.
            for where, cs in (("mid", [(0.5, 0.5)]), ("off", [(0.55, 0.45), (0.45, 0.55)])):
                for k in (0.0, 2.0):
                    mass, pixels = [], []
                    for ci, cj in cs:
                        w = np.zeros(space.n)
                        w[i], w[j] = ci, cj
                        blend = space.render(w, k=k)
                        ink = 1.0 - blend
                        # Share of the ink mass that is far from the truth, and
                        # (the cruder count) of the pixels darker than 0.5.
                        mass.append(float((ink * far).sum() / ink.sum()))
                        pixels.append(float(far[blend < 0.5].mean()))
                    fr[(k, where, "mass")].append(np.mean(mass))
                    fr[(k, where, "pixels")].append(np.mean(pixels))
        out[kind] = {k: float(np.mean(v)) for k, v in fr.items()}
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    args = ap.parse_args(argv)
    sizes = (256, 512) if args.quick else (256, 512, 1024)
    repeat = 15 if args.quick else 40
    lines = [
        "| size | render ms | floor ms | ratio | render+PNG ms | floor+PNG ms | ratio |",
        "|---|---|---|---|---|---|---|",
    ]
    print("\n".join(lines), flush=True)
    for size, ours, f, ours_png, f_png in speed(sizes, repeat):
        lines.append(
            f"| {size} | {ours:.2f} | {f:.2f} | {ours / f:.2f} | {ours_png:.2f} | {f_png:.2f} "
            f"| {ours_png / f_png:.2f} |"
        )
        print(lines[-1], flush=True)
    g = ghosting(["car"] if args.quick else ["mug", "car", "lamp"])
    glines = [
        "| kind | ink mass far, k=0 | k=2 | dark pixels far, k=0 | k=2 "
        "| off-centre ink mass far, k=0 | k=2 |",
        "|---|---|---|---|---|---|---|",
    ]
    for kind, fr in g.items():
        glines.append(
            f"| {kind} | {fr[(0.0, 'mid', 'mass')]:.3f} | {fr[(2.0, 'mid', 'mass')]:.3f} "
            f"| {fr[(0.0, 'mid', 'pixels')]:.3f} | {fr[(2.0, 'mid', 'pixels')]:.3f} "
            f"| {fr[(0.0, 'off', 'mass')]:.3f} | {fr[(2.0, 'off', 'mass')]:.3f} |"
        )
        print(glines[-1], flush=True)
    text = "\n".join(
        [
            "## render",
            "",
            f"`python benchmarks/render.py{' --quick' if args.quick else ''}` "
            f"({time.strftime('%Y-%m-%d')}, 2 cores). Median ms per frame, 3 contributing "
            "sketches; floor = three bare cv2.remap calls plus a weighted sum (plus one PNG "
            "encode with the same PNG settings) at that size, same run.",
            "",
            *lines,
            "",
            "Ghosting, at the midpoint of two neighbouring views (pairs 1-2, 2-3, 3-4 of 6): the "
            "share of the blend's ink mass farther than 3 px from the true interpolated strokes "
            "(midpoints of the two projections of every model edge point drawn in both views), "
            "and the share of "
            "pixels darker than 0.5 that are that far (this count favours k = 0, whose ghosts "
            "are faint enough to drop under the threshold). Lower is better. At the exact "
            "midpoint the two contributions tie and the blending function's first branch goes "
            "to the lower-indexed view, so k = 2 shows mostly that view where confidence is "
            "low; the off-centre columns average the points 0.05 to either side (c = 0.55 / "
            "0.45 and 0.45 / 0.55), where no tie is broken.",
            "",
            *glines,
            "",
        ]
    )
    from registration import _write_section

    _write_section(ROOT / "benchmarks" / "RESULTS.md", "render", text)
    return 0


if __name__ == "__main__":
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    sys.exit(main())
