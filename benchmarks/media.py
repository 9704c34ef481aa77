"""Section 3.1 on sketches as people draw them: refusals and traced ink per medium (issue 14).

For the first ``--shoes`` real shoe sketches (by file name) of
../shared/data/qmul_shoe_sketches and the generated mug, car and lamp views
(6 each), every medium of ``ss.datasets.MEDIA`` (seeded by the sketch's
index), ``ss.sketch.preprocess`` is run on the variant and two things are
counted:

- refusals: a ``RegistrationError`` (too few point samples);
- traced ink: the share of the as-drawn original's ink pixels (< 0.5)
  within 2.5 px of a centre-line pixel of the variant (a refused sketch
  traces 0). The scans have another size: their centre-line pixels are
  mapped back to the original's pixels, ``x = (x' + 0.5) W / W' - 0.5``,
  and the 2.5 px are the original's.

Also: the share of the variant's centre-line pixels within 2.5 px of the
original's ink (lines traced in paper noise are not strokes), and how many
variants ``ss.load_sketches`` already refuses as blank (no ink < 0.5). A
composite, "pencil, photographed, JPEG", is measured besides ``MEDIA``.

Targets: 0 refusals and a median traced share >= 0.95 in every medium.

Baseline, in the same process: ``preprocess`` of the package as it was at
``--baseline-ref`` (default: the last commit before issue 14's media
normalisation), extracted with ``git archive`` into a temporary folder and
imported under another name; ``--baseline-tree DIR`` names a folder that
holds a ``sketchsoup_nb`` package instead. Colour variants reach a
``preprocess`` that takes only grey images as Rec. 601 grey, the conversion
``ss.load_sketches`` applies.

    python benchmarks/media.py [--shoes 30] [--baseline-ref REF | --baseline-tree DIR] [--write]

Prints a table; with ``--write`` puts it in benchmarks/RESULTS.md (section
"media") with the command, and the first generated mug's media sheet in
benchmarks/media_sheet.png.
"""

import argparse
import importlib.util
import io as _io
import subprocess
import sys
import tarfile
import tempfile
import time
from pathlib import Path

import numpy as np
from scipy.spatial import cKDTree

import sketchsoup_nb as ss
from sketchsoup_nb.datasets import COLOUR_MEDIA, MEDIA, media_variant, synthetic_sketches
from sketchsoup_nb.sketch import media_sheet

ROOT = Path(__file__).resolve().parents[1]
SHOES = ROOT.parent / "shared" / "data" / "qmul_shoe_sketches"
#: The last commit before issue 14 changed section 3.1.
BASELINE_REF = "00210d0"
#: Ink pixels of the original, and how near a centre line they must be (px).
INK, NEAR = 0.5, 2.5
KINDS, VIEWS = ("mug", "car", "lamp"), 6
#: Rec. 601 luma, the grey ``ss.load_sketches`` makes of an RGB image.
REC601 = np.array([0.299, 0.587, 0.114], np.float32)


#: Composite media measured here besides MEDIA: a phone photo of a pencil
#: sketch, saved as JPEG.
BENCH_ONLY = {"pencil, photographed, JPEG": ("pencil", "photographed page", "JPEG")}
BENCH_MEDIA = (*MEDIA, *BENCH_ONLY)
#: The rows of the stored media sheet.
SHEET_MEDIA = (
    "as drawn",
    "pencil",
    "ballpoint",
    "marker",
    "photographed page",
    "JPEG",
    "low-resolution scan",
    "red pen",
)
COLOUR = (*COLOUR_MEDIA, *BENCH_ONLY)


def loads(variant):
    """Whether ``ss.load_sketches`` takes the variant (it refuses a page with no ink < 0.5)."""
    try:
        ss.load_sketches([variant, variant])
    except ss.InputError:
        return False
    return True


def load_sets(n_shoes, size):
    sets = {}
    if SHOES.exists():
        paths = sorted(SHOES.glob("*.png"))[:n_shoes]
        sets["shoes"] = ss.load_sketches(paths)
    else:
        print(f"shoes skipped: {SHOES} is absent", flush=True)
    sets["generated"] = [
        img for kind in KINDS for img in synthetic_sketches(kind, VIEWS, seed=0, size=size).images
    ]
    return sets


def baseline_package(ref=None, tree=None):
    """The ``sketchsoup_nb`` of another commit or folder, imported as ``sketchsoup_nb_old``."""
    if tree is None:
        data = subprocess.run(
            ["git", "-C", str(ROOT), "archive", "--format=tar", ref, "sketchsoup_nb"],
            check=True,
            capture_output=True,
        ).stdout
        tree = Path(tempfile.mkdtemp(prefix="sketchsoup_baseline_"))
        with tarfile.open(fileobj=_io.BytesIO(data)) as tar:
            tar.extractall(tree, filter="data")
    init = Path(tree) / "sketchsoup_nb" / "__init__.py"
    spec = importlib.util.spec_from_file_location(
        "sketchsoup_nb_old", init, submodule_search_locations=[str(init.parent)]
    )
    module = importlib.util.module_from_spec(spec)
    sys.modules["sketchsoup_nb_old"] = module
    spec.loader.exec_module(module)
    return module


class Code:
    """One version of ``preprocess`` and its ``RegistrationError``."""

    def __init__(self, name, package):
        self.name = name
        self.preprocess = package.sketch.preprocess
        self.refusal = package.errors.RegistrationError
        self.takes_colour = self._takes_colour()

    def _takes_colour(self):
        probe = np.ones((64, 64, 3), np.float32)
        probe[20:22, 8:56] = probe[8:56, 30:32] = 0.2
        try:
            return np.asarray(self.preprocess(probe).centerline).ndim == 2
        except self.refusal:
            return True
        except Exception:
            return False

    def run(self, variant):
        """``Preprocessed``, or None if refused."""
        if variant.ndim == 3 and not self.takes_colour:
            variant = np.clip(variant @ REC601, 0.0, 1.0).astype(np.float32)
        try:
            return self.preprocess(variant)
        except self.refusal:
            return None


def traced(original, variant, pre):
    """(share of the original's ink pixels within NEAR px of the variant's centre lines,
    share of those centre-line pixels within NEAR px of the original's ink)."""
    if pre is None:
        return 0.0, 0.0
    ys, xs = np.nonzero(pre.centerline)
    if len(xs) == 0:
        return 0.0, 0.0
    h, w = original.shape
    hv, wv = variant.shape[:2]
    line = np.stack([(xs + 0.5) * w / wv - 0.5, (ys + 0.5) * h / hv - 0.5], 1)
    iy, ix = np.nonzero(original < INK)
    ink = np.stack([ix, iy], 1).astype(np.float64)
    to_line, _ = cKDTree(line).query(ink, distance_upper_bound=NEAR + 1e-6)
    to_ink, _ = cKDTree(ink).query(line, distance_upper_bound=NEAR + 1e-6)
    return float(np.mean(to_line <= NEAR)), float(np.mean(to_ink <= NEAR))


def variant_of(image, medium, seed):
    """A medium of MEDIA, or a composite of BENCH_ONLY applied in order."""
    for step in BENCH_ONLY.get(medium, (medium,)):
        image = media_variant(image, step, seed=seed)
    return image


def measure(code, sets):
    """{(set, medium): (refused, total, median traced, median ink contrast, median width,
    variants ss.load_sketches calls blank, median share of the centre lines on ink)}."""
    out = {}
    for set_name, images in sets.items():
        for medium in BENCH_MEDIA:
            refused, shares, on_ink, contrast, width, blank = 0, [], [], [], [], 0
            for k, img in enumerate(images):
                variant = variant_of(img, medium, k)
                blank += not loads(variant)
                pre = code.run(variant)
                refused += pre is None
                share, precision = traced(img, variant, pre)
                shares.append(share)
                if pre is not None:
                    on_ink.append(precision)
                media = getattr(pre, "media", None)
                if media is not None:
                    contrast.append(float(media.ink_contrast))
                    width.append(float(media.stroke_width))
            out[set_name, medium] = (
                refused,
                len(images),
                float(np.median(shares)),
                float(np.median(contrast)) if contrast else None,
                float(np.median(width)) if width else None,
                blank,
                float(np.median(on_ink)) if on_ink else float("nan"),
            )
    return out


def write_sheet(path, sketch):
    """The media sheet of one sketch, as a 128-colour PNG."""
    from PIL import Image

    picture = media_sheet([(m, media_variant(sketch, m)) for m in SHEET_MEDIA])
    # A palette keeps the stored figure small (the paper noise defeats PNG's filters).
    palette = Image.fromarray(picture).quantize(128, method=Image.Quantize.FASTOCTREE)
    palette.save(path, optimize=True)


def _share(value):
    return "-" if np.isnan(value) else f"{value:.2f}"


def table(sets, ours, old, old_name):
    names = list(sets)
    head = ["medium"]
    for s in names:
        head += [f"{s} refused, ours", "old"]
    for s in names:
        head += [f"{s} traced, ours", "old", "ours / old"]
    for s in names:
        head += [f"{s} lines on ink, ours", "old"]
    head += ["ink contrast, width (ours, " + ", ".join(names) + ")"]
    head += ["load_sketches: blank (" + ", ".join(names) + ")"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for medium in BENCH_MEDIA:
        cells = [medium + (" (RGB)" if medium in COLOUR else "")]
        for s in names:
            r, n, *_ = ours[s, medium]
            cells += [f"{r}/{n}", f"{old[s, medium][0]}/{n}"]
        for s in names:
            a, b = ours[s, medium][2], old[s, medium][2]
            cells += [f"{a:.2f}", f"{b:.2f}", f"{a / b:.2f}" if b > 0 else "-"]
        for s in names:
            cells += [_share(ours[s, medium][6]), _share(old[s, medium][6])]
        media = [
            f"{ours[s, medium][3]:.2f}, {ours[s, medium][4]:.1f} px"
            for s in names
            if ours[s, medium][3] is not None
        ]
        cells.append("; ".join(media) if media else "-")
        cells.append(", ".join(f"{ours[s, medium][5]}/{ours[s, medium][1]}" for s in names))
        lines.append("| " + " | ".join(cells) + " |")
    return lines


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--shoes", type=int, default=30, help="real shoe sketches, first by name")
    parser.add_argument("--size", type=int, default=256, help="side of the generated sketches")
    parser.add_argument("--baseline-ref", default=BASELINE_REF, help="git ref of the old code")
    parser.add_argument("--baseline-tree", help="a folder holding the old sketchsoup_nb instead")
    parser.add_argument("--write", action="store_true", help="update benchmarks/RESULTS.md")
    args = parser.parse_args(argv)

    sets = load_sets(args.shoes, args.size)
    old_name = args.baseline_tree or f"commit {args.baseline_ref}"
    old_code = Code("old", baseline_package(args.baseline_ref, args.baseline_tree))
    our_code = Code("ours", ss)
    t0 = time.perf_counter()
    ours = measure(our_code, sets)
    t1 = time.perf_counter()
    old = measure(old_code, sets)
    t2 = time.perf_counter()
    lines = table(sets, ours, old, old_name)
    print("\n".join(lines), flush=True)
    sizes = ", ".join(f"{len(v)} {k}" for k, v in sets.items())
    notes = (
        f"Sketches: {sizes} (the generated: {', '.join(KINDS)}, {VIEWS} views of "
        f"{args.size} px; shoes 256 px). Old = `preprocess` at {old_name}, imported in the "
        f"same process. Refused: `RegistrationError`. Traced: median over sketches of the "
        f"share of the as-drawn ink pixels (< {INK}) within {NEAR} px of a centre-line pixel "
        "of the variant, 0 for a refused sketch; scans mapped back to the original's pixels. "
        f"Lines on ink: median over the sketches not refused of the share of the variant's "
        f"centre-line pixels within {NEAR} px of the original's ink (spurious lines traced "
        "in paper noise lower it). "
        "Colour variants (RGB) are given as Rec. 601 grey to a preprocess that takes only "
        f"grey (ours: {'colour' if our_code.takes_colour else 'grey'}, old: "
        f"{'colour' if old_code.takes_colour else 'grey'}). Targets: 0 refusals, traced "
        f">= 0.95 in every medium. Blank: variants that `ss.load_sketches` refuses before "
        "preprocess (its darkest pixel less than 0.05 darker than its paper; before this "
        "issue: no ink darker than 0.5, which refused every pencil, soft pencil and blue "
        f"pencil variant). Time for all variants: ours {t1 - t0:.1f} s, "
        f"old {t2 - t1:.1f} s."
    )
    print(notes)
    if args.write:
        from registration import _write_section

        command = "python benchmarks/media.py" + " ".join(
            [""] + [a for a in (argv if argv is not None else sys.argv[1:]) if a != "--write"]
        )
        write_sheet(ROOT / "benchmarks" / "media_sheet.png", sets["generated"][0])
        section = [
            "## media",
            "",
            f"`{command} --write` ({time.strftime('%Y-%m-%d')}, 2 cores).",
            "",
            *lines,
            "",
            notes,
            "",
            "The first generated mug in every medium, with what section 3.1 makes of it "
            "(`ss.sketch.media_sheet`): [media_sheet.png](media_sheet.png).",
            "",
        ]
        _write_section(ROOT / "benchmarks" / "RESULTS.md", "media", "\n".join(section))
    return 0


if __name__ == "__main__":
    sys.exit(main())
