"""Ink continuity at the vertices of the design space (issue 14, item 4).

For every vertex e_i of a registered space, the ink (sum of 1 - intensity)
of frames at (1 - d) e_i + d e_j, for every other sketch j and for d spread
evenly over every two other sketches, divided by the ink of the frame at e_i
(the sketch itself); worst over vertices and neighbours, for k in (0, 1, 2,
5) and d in (0.01, 0.05). Target: within 1 +- 0.05.

Ours is ``Renderer.render``. The baseline, in the same process, is the old
contrast normalisation (before issue 14): the same blend rescaled so that its
99.5th ink percentile matches the contributions' mean of the *unwarped*
sketches' percentiles. Resampling softens thin strokes as soon as they move,
so that rescaling gave the frames next to a vertex up to 1.4x the vertex's ink.

Spaces: (a) generated car sketches, 4 views at 256 px; (b) 4 real shoe
sketches from ../shared/data/qmul_shoe_sketches, as drawn and with their ink
at 40 % (``1 - 0.4 * (1 - img)``, a light pencil) rendered through the fields
registered on the dark ones (today's preprocessing refuses light ink);
(c) one shoe and three smooth 6 % warps of it (``deformed_pair``, no hatching
or erasing), at 40 % ink.

    python benchmarks/vertex_ink.py [--write]

With --write the tables go to benchmarks/RESULTS.md, section "vertex ink".
"""

import argparse
import itertools
import sys
import time
from pathlib import Path

import cv2
import numpy as np

import sketchsoup_nb as ss
from sketchsoup_nb.datasets import deformed_pair, synthetic_sketches
from sketchsoup_nb.sketch._blend import Renderer

ROOT = Path(__file__).resolve().parents[1]
SHOES = ROOT.parent / "shared" / "data" / "qmul_shoe_sketches"
KS = (0.0, 1.0, 2.0, 5.0)
DELTAS = (0.01, 0.05)


def lighter(images, strength=0.4):
    return [np.float32(1.0) - np.float32(strength) * (1.0 - im) for im in images]


def old_render(r, weights, k):
    """The frame as rendered before issue 14: the blend's 99.5th ink percentile
    rescaled to the contributions' mean percentile of the unwarped sketches."""
    weights = np.asarray(weights, np.float64)
    contributors = np.flatnonzero(weights > 0)
    if len(contributors) == 1:
        return r.render(weights, k=k)
    ink = 1.0 - r.render(weights, k=k, contrast=False)
    level = sum(float(weights[i]) * r.ink_level[i] for i in contributors)
    now = r._ink_level(np.ascontiguousarray(ink, np.float32))
    scale = level / now if now > 1e-3 else 1.0
    return 1.0 - np.minimum(ink * scale, 1.0)


def neighbours(n, i, d):
    """Weights (1 - d) e_i + d e_j for every j, and with d split over two j."""
    e = np.zeros(n)
    e[i] = 1.0
    others = [j for j in range(n) if j != i]
    out = []
    for group in [(j,) for j in others] + list(itertools.combinations(others, 2)):
        w = (1.0 - d) * e
        for j in group:
            w[j] += d / len(group)
        out.append(w)
    return out


def ink_ratios(render, n):
    """{(k, d): (lowest, highest) ink ratio over vertices and neighbours}."""
    out = {}
    for k, d in itertools.product(KS, DELTAS):
        ratios = []
        for i in range(n):
            e = np.zeros(n)
            e[i] = 1.0
            base = float((1.0 - render(e, k)).sum())
            ratios += [float((1.0 - render(w, k)).sum()) / base for w in neighbours(n, i, d)]
        out[(k, d)] = (min(ratios), max(ratios))
    return out


def spaces():
    """(name, renderer) of the measured spaces; shoes only with ../shared/data."""
    data = synthetic_sketches("car", views=4, seed=0, size=256)
    car = ss.register(data.images)
    yield "generated car, 4 views, 256 px", car.renderer
    if not SHOES.exists():
        print(f"({SHOES} is absent: shoe spaces skipped)", flush=True)
        return
    files = sorted(SHOES.glob("*.png"))[:4]
    shoes = ss.register([ss.read_image(f, mode="grey") for f in files])
    yield "4 real shoes, as drawn", shoes.renderer
    light = lighter(shoes.images)
    yield (
        "4 real shoes, 40 % ink",
        Renderer(light, shoes.warp_field, shoes.confidence_map, len(light) - 2),
    )
    one = ss.read_image(files[0], mode="grey")
    warps = [
        deformed_pair(one, 0.06, seed=s, erase=0.0, hatching=False).deformed for s in (1, 2, 3)
    ]
    pair = ss.register([one, *warps])
    light = lighter(pair.images)
    yield (
        "1 shoe + 3 warps of 6 %, 40 % ink",
        Renderer(light, pair.warp_field, pair.confidence_map, len(light) - 2),
    )


def along_edges(render, n, k, steps=21):
    """Ink of frames along every edge e_i -> e_j over the linear interpolation
    of the two sketches' ink: (lowest, highest, largest change between
    neighbouring frames 1/(steps - 1) apart)."""
    masses = []
    for i in range(n):
        e = np.zeros(n)
        e[i] = 1.0
        masses.append(float((1.0 - render(e, k)).sum()))
    lo, hi, jump = np.inf, -np.inf, 0.0
    for i, j in itertools.combinations(range(n), 2):
        prev = None
        for t in np.linspace(0.0, 1.0, steps):
            w = np.zeros(n)
            w[i], w[j] = 1.0 - t, t
            r = float((1.0 - render(w, k)).sum()) / ((1 - t) * masses[i] + t * masses[j])
            lo, hi = min(lo, r), max(hi, r)
            if prev is not None:
                jump = max(jump, abs(r - prev))
            prev = r
    return lo, hi, jump


def edge_table(r):
    lines = [
        "Along every edge e_i -> e_j (21 frames): ink over the linear interpolation of the "
        "two sketches' ink, lowest - highest, and the largest change between neighbouring "
        "frames (pulsing):",
        "",
        "| k | ours | ours, largest step | old | old, largest step |",
        "|---|---|---|---|---|",
    ]
    for k in (0.0, 2.0):
        lo, hi, jump = along_edges(lambda w, k, r=r: r.render(w, k=k), r.n, k)
        olo, ohi, ojump = along_edges(lambda w, k, r=r: old_render(r, w, k), r.n, k)
        lines.append(
            f"| {k:g} | {lo:.3f} - {hi:.3f} | {jump:.3f} | {olo:.3f} - {ohi:.3f} | {ojump:.3f} |"
        )
    return lines + [""]


def table(name, ours, old):
    lines = [
        f"**{name}**: ink ratio to the vertex frame, lowest - highest over every vertex "
        "and neighbour",
        "",
        "| k | d | ours | old (unwarped reference) |",
        "|---|---|---|---|",
    ]
    for k, d in itertools.product(KS, DELTAS):
        lo, hi = ours[(k, d)]
        olo, ohi = old[(k, d)]
        lines.append(f"| {k:g} | {d:g} | {lo:.3f} - {hi:.3f} | {olo:.3f} - {ohi:.3f} |")
    worst = max(max(abs(lo - 1), abs(hi - 1)) for lo, hi in ours.values())
    worst_old = max(max(abs(lo - 1), abs(hi - 1)) for lo, hi in old.values())
    lines += ["", f"Largest departure from 1: ours {worst:.3f}, old {worst_old:.3f}.", ""]
    return lines


def strip(r, n, path, i=0, j=1, ts=(0.0, 0.01, 0.05, 0.2, 0.5), k=2.0):
    """Frames leaving vertex i towards j, ours above, old below, as one PNG."""
    rows = []
    for fn in (lambda w: r.render(w, k=k), lambda w: old_render(r, w, k)):
        frames = []
        for t in ts:
            w = np.zeros(n)
            w[i], w[j] = 1.0 - t, t
            frames.append(fn(w))
        rows.append(np.hstack(frames))
    cv2.imwrite(str(path), np.clip(np.vstack(rows) * 255 + 0.5, 0, 255).astype(np.uint8))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--write", action="store_true")
    ap.add_argument("--strips", help="folder for PNG strips of frames leaving vertex 0")
    args = ap.parse_args(argv)
    lines = []
    for name, r in spaces():
        ours = ink_ratios(lambda w, k, r=r: r.render(w, k=k), r.n)
        old = ink_ratios(lambda w, k, r=r: old_render(r, w, k), r.n)
        block = table(name, ours, old) + edge_table(r)
        print("\n".join(block), flush=True)
        lines += block
        if args.strips:
            slug = "".join(c if c.isalnum() else "_" for c in name)
            strip(r, r.n, Path(args.strips) / f"vertex_{slug}.png")
    if args.write:
        text = "\n".join(
            [
                "## vertex ink",
                "",
                f"`python benchmarks/vertex_ink.py --write` ({time.strftime('%Y-%m-%d')}, "
                "2 cores). Ink (sum of 1 - intensity) of the frame at (1 - d) e_i + d e_j "
                "(every other j, and d split over every two) over that of the frame at e_i, "
                "the sketch itself. Target: 1 +- 0.05. Old: the contrast normalisation "
                "before issue 14, whose reference was the unwarped sketches' 99.5th ink "
                "percentile; ours takes it from the sketches as warped into the frame.",
                "",
                *lines,
            ]
        )
        from registration import _write_section

        _write_section(ROOT / "benchmarks" / "RESULTS.md", "vertex ink", text)
    return 0


if __name__ == "__main__":
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    sys.exit(main())
