"""Smooth sequences made smooth (issue 7): energy per stage, chroma jumps, fold-overs, speed.

For each data set (the Weizmann horses on white, in colour, and the UCI
leaves, binary) a random subset of ``--subset`` images becomes a Collection
(M = 100, IDSC, cached in ``--cache``), its graph is built (k = 10) and each
test sequence is the smooth path (Dijkstra on the line graph, section 5.1)
between a random source and target, the pairs drawn among those whose path
has at least 4 images. For each sequence:

- the mean smoothness energy (eq. 5 over the contour trajectories) of the raw
  sequence, after alignment (eq. 9) and after de-wobbling (section 6.1);
- the mean CIELAB chroma jump between consecutive images before and after
  colour stabilisation (section 6.2; skipped for the binary leaves);
- the fraction of triangles folded over (negative area) in the in-between
  frames of our morph (one triangulation per consecutive pair) beside a
  direct two-image triangulation morph from the end-to-end IDSC
  correspondence (the paper's baseline, figure 8 bottom row), in the same run.

Then the time per morph frame with the images scaled to 512 px.

Morph quality (issue 15), on the frames themselves (``collection.frame_masks``
finds each frame's silhouette by the rule the sequence used on its images),
for the textures ``"all"``, ``"ends"`` and 3:

- popping (``collection.popping``): the silhouette change between
  consecutive frames (XOR area over the mean of the two areas) over the
  median change of the same image pair, its maximum over each morph; the
  median and the worst over the morphs (targets <= 2 and <= 3);
- enclosed background (``collection.enclosed_background``) of the worst
  frame against the worst sequence image of the same sequence (target: frame
  <= image + 0.001);
- chroma (horses): the mean CIELAB chroma magnitude of the object in each
  frame; a sequence greys out when some in-between frame is more than 0.5
  below the less saturated of the first and last frames;
- ``Sequence.dewobble_report()`` (IoU of each de-wobbled mask with its
  aligned mask, largest local stretch of the warp), when the method exists.

A contact sheet of 24 consecutive frames (steps 8, textures "all") around
images 1..3 of the first sequence of each data set goes to
benchmarks/morph_sheet_<data>[_<tag>].png.

    python benchmarks/sequences.py [--pairs 20] [--subset 300] [--seed 0] [--tag before] [--write]

Prints the tables; ``--write`` puts them in benchmarks/RESULTS.md (sections
"sequences" and "morph quality (issue 15)[, <tag>]"). Other figures go to
/tmp/sequences_*.png.
"""

import argparse
import hashlib
import sys
import time
from pathlib import Path

import cv2
import numpy as np

from sketchsoup_nb import io
from sketchsoup_nb.collection import (
    Collection,
    chroma_magnitudes,
    enclosed_background,
    frame_masks,
    popping,
)
from sketchsoup_nb.collection._sequence import Sequence
from sketchsoup_nb.errors import NoPathError

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT.parent / "shared" / "data"
SETS = {
    "horses (colour)": DATA / "weizmann_horses" / "fg_white",
    "leaves (binary)": DATA / "leaves_uci100",
}
sys.path.insert(0, str(ROOT / "benchmarks"))

#: The textures modes measured, as passed to ``Sequence.frames``.
TEXTURES = ("all", "ends", 3)

#: Issue 15's targets.
POP_MEDIAN, POP_WORST, ENCLOSED_SLACK, CHROMA_SLACK = 2.0, 3.0, 0.001, 0.5
#: Coverage (0-255) from which a frame pixel counts as drawn fully opaque.
OPAQUE = 250
IOU_MIN, STRETCH_MAX, MS_MAX = 0.95, 1.5, 50.0

#: Contact sheet: frames, columns, cell side in pixels.
SHEET_FRAMES, SHEET_COLUMNS, SHEET_CELL = 24, 8, 96


def _collection(folder, subset, rng, cache):
    """A Collection of a random subset of ``folder`` (symbolic links), graph built."""
    files = io.list_images(folder)
    pick = sorted(rng.choice(len(files), min(subset, len(files)), replace=False))
    # The folder is named by the images it holds, so that another subset never adds to it.
    digest = hashlib.sha1(",".join(files[i].name for i in pick).encode()).hexdigest()[:8]
    sub = Path(cache) / f"{folder.parent.name}_{folder.name}_{len(pick)}_{digest}"
    sub.mkdir(parents=True, exist_ok=True)
    for i in pick:
        link = sub / files[i].name
        if not link.exists():
            link.symlink_to(files[i])
    t0 = time.perf_counter()
    coll = Collection.from_folder(sub, cache=sub / "cache.sqlite", progress=True)
    coll.build_graph(k=10, progress=True)
    coll.line_graph(progress=True)
    return coll, time.perf_counter() - t0


def _pairs(coll, rng, count, min_length=4):
    """``count`` random (source, target) pairs whose smooth path has >= min_length images."""
    out, tries = [], 0
    while len(out) < count and tries < 50 * count:
        tries += 1
        s, t = rng.choice(len(coll.ids), 2, replace=False)
        try:
            path = coll.smooth_path(coll.ids[s], coll.ids[t])
        except NoPathError:
            continue
        if len(path) >= min_length:
            out.append(path)
    return out


def _frame_backgrounds(backgrounds, steps):
    """The background colour of each morph frame: image k's blended into k + 1's over t."""
    bgs = np.asarray(backgrounds, np.float64)
    t = np.arange(steps)[:, None] / steps
    out = [(1 - t) * bgs[k] + t * bgs[k + 1] for k in range(len(bgs) - 1)]
    return np.concatenate([*out, bgs[-1:]])


def _quality(seq, steps, textures, colour):
    """The issue 15 measures of one morph; the frames too (for the contact sheet)."""
    try:
        rgba = seq.frames(steps=steps, textures=textures, rgba=True)
    except TypeError:  # a morph without coverage (before issue 15)
        rgba = None
    if rgba is None:
        frames = seq.frames(steps=steps, textures=textures)
    else:
        frames = [np.ascontiguousarray(f[..., :3]) for f in rgba]
    masks = frame_masks(frames, _frame_backgrounds(seq.backgrounds, steps))
    worst, ratios = popping(masks, steps)
    images = frame_masks(seq.images, seq.backgrounds)
    out = {
        "pop": worst,
        # Does the largest change come into or out of a sequence image?
        "at_image": int(np.argmax(ratios)) % steps in (0, steps - 1),
        "enc_frame": max(enclosed_background(m) for m in masks),
        "enc_image": max(enclosed_background(m) for m in images),
    }
    if colour:
        chroma = chroma_magnitudes(frames, masks)
        ends = min(chroma[0], chroma[-1])
        out["dip"] = float(ends - np.nanmin(chroma[1:-1]))
        # The same within each pair: its in-between frames against its two junction frames.
        per_pair = chroma[:-1].reshape(-1, steps)
        junctions = np.minimum(chroma[:-1:steps], chroma[steps::steps])
        out["pair_dip"] = float(np.nanmax(junctions[:, None] - per_pair[:, 1:]))
        if rgba is not None:
            # The same on the pixels the morph draws fully opaque: the object's own
            # colour, without the fading parts and soft edges laid over the paper.
            opaque = [m & (f[..., 3] >= OPAQUE) for m, f in zip(masks, rgba, strict=True)]
            chroma = chroma_magnitudes(frames, opaque)
            out["dip_opaque"] = float(min(chroma[0], chroma[-1]) - np.nanmin(chroma[1:-1]))
    return out, frames, masks


def _sheet(frames, masks, steps):
    """24 consecutive frames around images 1..3 (a junction in every row when it fits).

    The frames are cropped to the box holding every one of their silhouettes
    (plus a 4 % margin), so that the object fills the cells.
    """
    start = max(0, min(steps // 2, len(frames) - SHEET_FRAMES))
    union = np.logical_or.reduce(masks[start : start + SHEET_FRAMES])
    ys, xs = np.nonzero(union)
    h, w = union.shape
    pad = round(0.04 * max(h, w))
    y0, y1 = max(0, ys.min() - pad), min(h, ys.max() + pad + 1)
    x0, x1 = max(0, xs.min() - pad), min(w, xs.max() + pad + 1)
    picked = [f[y0:y1, x0:x1] for f in frames[start : start + SHEET_FRAMES]]
    labels = [
        f"image {j // steps}" if j % steps == 0 else f"{j // steps}+{j % steps}/{steps}"
        for j in range(start, start + len(picked))
    ]
    return io.contact_sheet(picked, columns=SHEET_COLUMNS, cell=SHEET_CELL, labels=labels)


def _frame_timing(seq, size=512, steps=8, textures="all"):
    h, w = seq.images[0].shape[:2]
    s = size / max(h, w)
    images = [
        cv2.resize(im, (round(w * s), round(h * s)), interpolation=cv2.INTER_LINEAR)
        for im in seq.stages["raw"].images
    ]
    big = Sequence.from_images(images, M=seq.settings["M"]).align()
    t0 = time.perf_counter()
    for k in range(len(big) - 1):
        big.mesh(k)
    mesh_ms = 1000 * (time.perf_counter() - t0) / (len(big) - 1)
    times = []
    gen = big.iter_frames(steps=steps, textures=textures)
    t = time.perf_counter()
    for i, _ in enumerate(gen):
        now = time.perf_counter()
        if i % steps:  # in-between frames only: junctions are copies
            times.append(now - t)
        t = now
    return float(np.median(times)) * 1000, mesh_ms, big.images[0].shape[:2]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--pairs", type=int, default=20)
    ap.add_argument("--subset", type=int, default=300)
    ap.add_argument("--steps", type=int, default=8)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--cache", default="/tmp/sketchsoup_sequences_bench")
    ap.add_argument("--write", action="store_true")
    ap.add_argument(
        "--tag",
        default=None,
        help='names the morph quality section ("morph quality (issue 15), TAG") and the sheets',
    )
    args = ap.parse_args(argv)
    rng = np.random.default_rng(args.seed)
    rows, timing, builds, quality, wobble, sheets = [], [], [], [], [], []
    for label, folder in SETS.items():
        coll, build_s = _collection(folder, args.subset, rng, args.cache)
        builds.append((label, len(coll), build_s))
        keys = ("raw", "aligned", "dewobbled", "c0", "c1", "ours", "direct", "s", "n")
        stats = {k: [] for k in keys}
        measures = ("pop", "at_image", "enc_frame", "enc_image", "dip", "pair_dip", "dip_opaque")
        q = {mode: {key: [] for key in measures} for mode in TEXTURES}
        iou, stretch = [], []
        for n, ids in enumerate(_pairs(coll, rng, args.pairs)):
            t0 = time.perf_counter()
            out = coll.sequence(ids)
            stats["s"].append(time.perf_counter() - t0)
            stats["n"].append(len(ids))
            for stage in ("raw", "aligned", "dewobbled"):
                stats[stage].append(out.energy(stage))
            if not out.binary:
                stats["c0"].append(out.chroma_jumps("dewobbled").mean())
                stats["c1"].append(out.chroma_jumps("colour").mean())
            stats["ours"].append(float(out.fold_over(args.steps).mean()))
            stats["direct"].append(float(out.fold_over(args.steps, direct=True).mean()))
            for mode in TEXTURES:
                got, frames, masks = _quality(out, args.steps, mode, colour=not out.binary)
                for key, value in got.items():
                    q[mode][key].append(value)
                if n == 0 and mode == "all":
                    name = label.split()[0]
                    path = (
                        ROOT
                        / "benchmarks"
                        / (
                            f"morph_sheet_{name}_{args.tag}.png"
                            if args.tag
                            else f"morph_sheet_{name}.png"
                        )
                    )
                    io.save_image(path, _sheet(frames, masks, args.steps))
                    sheets.append((label, path.name, len(ids)))
                del frames, masks
            if hasattr(out, "dewobble_report"):
                report = out.dewobble_report()
                iou.append(np.asarray(report["iou"], np.float64))
                stretch.append(np.asarray(report["stretch"], np.float64))
            if n == 0:
                tag = label.split()[0]
                io.save_image(f"/tmp/sequences_{tag}_stages.png", out.before_after_figure())
                frames = out.frames(steps=4)
                ends = out.frames(steps=4, textures="ends")
                direct = out.direct_frames(steps=len(frames) - 1)
                io.save_image(
                    f"/tmp/sequences_{tag}_morph.png",
                    io.contact_sheet(
                        frames[::2] + ends[::2] + direct[::2], columns=len(frames[::2]), cell=128
                    ),
                )
                if not out.binary:
                    ms, mesh_ms, hw = _frame_timing(out, steps=args.steps)
                    ms_e, _, _ = _frame_timing(out, steps=args.steps, textures="ends")
                    timing.append((label, hw, ms, ms_e, mesh_ms))
            print(
                f"{label} #{n} ({len(ids)} images): energy {stats['raw'][-1]:.1f} / "
                f"{stats['aligned'][-1]:.1f} / {stats['dewobbled'][-1]:.2f}, folds ours "
                f"{stats['ours'][-1]:.4f} direct {stats['direct'][-1]:.4f}, "
                f"{stats['s'][-1]:.1f} s; popping "
                + " / ".join(f"{m}: {q[m]['pop'][-1]:.2f}" for m in TEXTURES)
                + f", enclosed frame {q['all']['enc_frame'][-1]:.4f} image "
                f"{q['all']['enc_image'][-1]:.4f}",
                flush=True,
            )
        rows.append((label, stats))
        quality.append((label, q))
        wobble.append((label, iou, stretch))
        coll.close()

    def med(v):
        return f"{np.median(v):.3g}" if len(v) else "n/a (binary)"

    def mean(v):
        return f"{np.mean(v):.3g}" if len(v) else "n/a (binary)"

    lines = [
        "## sequences",
        "",
        f"Issue 7. Per data set, a random subset of {args.subset} images becomes a "
        "Collection (graph k = 10); each sequence is the smooth path (Dijkstra on L(G)) between "
        f"a random source and target, {args.pairs} pairs whose path has at least 4 images. "
        "M = 100, lambda = 4, gamma = 1, 10 filter passes, MLS similarity. Energy: mean eq. 5 "
        "over the contour trajectories of all triplets, px^2 (median over sequences); "
        "'stages lower' counts the sequences where raw > aligned > de-wobbled. Chroma "
        "jump: distance of mean CIELAB (a, b) between consecutive images, before (de-wobbled) "
        f"and after stabilisation (mean). Fold-over: mean fraction of triangles with negative "
        f"area over the {args.steps - 1} in-between frames of each pair (ours) or of the one "
        "end-to-end pair (direct two-image morph from the end-to-end IDSC correspondence); "
        "'ours fewer' counts the sequences where ours folds fewer (ties at 0 count). Graph "
        "build: descriptors, graph and line graph, read from the cache in --cache when it is "
        "warm (then about 0 s).",
        "",
        "| data | images | graph build s | path length (median) | energy raw | aligned "
        "| de-wobbled | stages lower | chroma jump before | after | fold-over ours | direct "
        "| ours fewer | s per sequence |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for (label, s), (_, n_images, build_s) in zip(rows, builds, strict=True):
        lower = sum(
            a > b > c for a, b, c in zip(s["raw"], s["aligned"], s["dewobbled"], strict=True)
        )
        fewer = sum(o < d or o == d == 0 for o, d in zip(s["ours"], s["direct"], strict=True))
        lines.append(
            f"| {label} | {n_images} | {build_s:.0f} | {np.median(s['n']):.0f} | "
            f"{med(s['raw'])} | {med(s['aligned'])} | {med(s['dewobbled'])} | "
            f"{lower}/{len(s['raw'])} | {mean(s['c0'])} | {mean(s['c1'])} | "
            f"{mean(s['ours'])} | {mean(s['direct'])} | {fewer}/{len(s['ours'])} | "
            f"{med(s['s'])} |"
        )
    lines += [
        "",
        "Morph speed (the first horse sequence scaled so its canvas's longest side is 512 px; "
        f"median over the in-between frames, steps = {args.steps}; the pair triangulations are "
        "built once, timed apart):",
        "",
        "| data | canvas | ms per frame, textures all | ms per frame, ends | ms per pair mesh |",
        "|---|---|---|---|---|",
    ]
    for label, hw, ms, ms_e, mesh_ms in timing:
        lines.append(f"| {label} | {hw[1]}x{hw[0]} | {ms:.1f} | {ms_e:.1f} | {mesh_ms:.1f} |")
    cmd = " ".join(["python benchmarks/sequences.py", *(argv or sys.argv[1:])])
    lines += ["", f"Reproduce: `{cmd}`"]
    text = "\n".join(lines)
    print(text)
    section = "morph quality (issue 15)" + (f", {args.tag}" if args.tag else "")
    qtext = _quality_text(section, args, quality, wobble, timing, sheets, cmd)
    print(qtext)
    if args.write:
        from registration import _write_section

        _write_section(ROOT / "benchmarks" / "RESULTS.md", "sequences", text)
        _write_section(ROOT / "benchmarks" / "RESULTS.md", section, qtext)
    return 0


def _fmt(v, spec=".3g"):
    return "n/a" if v is None or not np.isfinite(v) else format(v, spec)


def _quality_text(section, args, quality, wobble, timing, sheets, cmd):
    """The morph quality section of RESULTS.md: one row per data set and textures mode."""
    lines = [
        f"## {section}",
        "",
        f"Issue 15, measured on the frames (steps = {args.steps}) of the same {args.pairs} "
        f"sequences per data set as the section 'sequences' (subset {args.subset}, seed "
        f"{args.seed}). Silhouettes: `collection.frame_masks` (the rule `Sequence.from_images` "
        "applies to its images, relative to each frame's background). Popping: per morph, the "
        "largest ratio of a silhouette change between consecutive frames (XOR area over the "
        "mean of the two masks' areas) to the median change of its image pair; median and "
        f"worst over the morphs (targets <= {POP_MEDIAN:g} and <= {POP_WORST:g}); 'at an "
        "image' counts the morphs whose largest change is one into or out of a sequence "
        "image (a frame k * steps). Enclosed "
        "background: background pixels not connected to the border over the foreground "
        "area, the worst frame of each sequence against its worst sequence image (the images "
        "are the baseline: median over the sequences, their ratio, and the sequences where "
        f"frame <= image + {ENCLOSED_SLACK:g}). Chroma (horses): mean CIELAB chroma "
        "magnitude of the object per frame; 'greys out' counts the sequences where an "
        f"in-between frame is more than {CHROMA_SLACK:g} below the smaller of the first and "
        "last frames' (target 0), 'dip' is the median of min(ends) - min(in-between); 'within "
        "a pair' does the same for the frames strictly between two sequence images against the "
        "smaller of those two (the cross-dissolve alone, without the colour stage's own "
        "inner images); 'opaque' does the first on the pixels the morph draws with alpha >= "
        f"{OPAQUE}/255 (its coverage, `frames(rgba=True)`), which leaves out the parts that fade "
        "in or out and the soft edges, laid over the paper. Enclosed background cells: median "
        "over the sequences (mean).",
        "",
        "| data | textures | popping median | popping worst | popping pass | at an image "
        "| enclosed, worst "
        "frame | worst image | frame / image (medians) | frame <= image + 0.001 | greys out | "
        "chroma dip | greys within a pair | dip within a pair | greys, opaque | dip, opaque |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for label, q in quality:
        for mode in TEXTURES:
            r = q[mode]
            pop = np.asarray(r["pop"])
            ef, ei = np.asarray(r["enc_frame"]), np.asarray(r["enc_image"])
            ok = bool(len(pop)) and np.median(pop) <= POP_MEDIAN and pop.max() <= POP_WORST
            within = int(np.sum(ef <= ei + ENCLOSED_SLACK))
            ratio = np.median(ef) / np.median(ei) if np.median(ei) > 0 else np.inf
            colour = []
            for key in ("dip", "pair_dip", "dip_opaque"):
                if r[key]:
                    dip = np.asarray(r[key])
                    colour += [f"{int(np.sum(dip > CHROMA_SLACK))}/{len(dip)}"]
                    colour += [_fmt(float(np.median(dip)))]
                else:
                    colour += ["n/a (binary)"] * 2
            lines.append(
                f"| {label} | {mode!r} | {_fmt(float(np.median(pop)))} | "
                f"{_fmt(float(pop.max()))} | {'yes' if ok else 'no'} | "
                f"{sum(r['at_image'])}/{len(pop)} | "
                f"{np.median(ef):.4f} ({ef.mean():.4f}) | {np.median(ei):.4f} ({ei.mean():.4f}) "
                f"| {_fmt(ratio)} | {within}/{len(ef)} | " + " | ".join(colour) + " |"
            )
    lines += [
        "",
        f"De-wobbling (`Sequence.dewobble_report()`, targets IoU >= {IOU_MIN:g}, stretch <= "
        f"{STRETCH_MAX:g}; over the inner images of all sequences):",
        "",
        "| data | IoU median | IoU worst | stretch median | stretch worst |",
        "|---|---|---|---|---|",
    ]
    for label, iou, stretch in wobble:
        if iou:
            a, s = np.concatenate(iou), np.concatenate(stretch)
            cells = [_fmt(np.median(a), ".4f"), _fmt(a.min(), ".4f")]
            cells += [_fmt(np.median(s), ".3f"), _fmt(s.max(), ".3f")]
        else:
            cells = ["n/a (no Sequence.dewobble_report)"] + ["n/a"] * 3
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    lines += [""]
    for label, _, ms, ms_e, _ in timing:
        lines.append(
            f"Speed ({label}, 512 px canvas): {ms:.1f} ms per frame with textures 'all', "
            f"{ms_e:.1f} with 'ends' (target <= {MS_MAX:g}); energies per stage and fold-over "
            "against the direct morph: section 'sequences'."
        )
    lines += [""]
    for label, name, n in sheets:
        lines += [
            f"Contact sheet, {label}: `benchmarks/{name}`, {SHEET_FRAMES} consecutive frames "
            f"of the first sequence ({n} images), textures 'all', around images 1..3:",
            "",
            f"![{label}, {SHEET_FRAMES} morph frames]({name})",
            "",
        ]
    lines += [f"Reproduce: `{cmd}`"]
    return "\n".join(lines)


if __name__ == "__main__":
    sys.exit(main())
