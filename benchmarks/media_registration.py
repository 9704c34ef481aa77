"""Registration of a sketch pair in other media against the same pair as drawn (issue 14).

For the first ``--shoes`` real shoe sketches of ../shared/data/qmul_shoe_sketches
(by file name), ``ss.datasets.deformed_pair`` makes a deformed copy with a
known warp (``--amplitude``, 6 % of the size by default, as case (b) of
``benchmarks/registration.py``). Each medium of ``ss.datasets.MEDIA`` is then
applied to both drawings of the pair (the original with seed k, the copy with
seed k + 1000, so the two are not the same rendering), the pair is registered
with ``ss.register`` and scored by ``DeformedPair.registration_error`` at the
ink pixels of the as-drawn original.

Baseline, in the same run: the as-drawn pair, registered by the same code.
Target: the median error of every medium within 15 % of the as-drawn one
(ratio <= 1.15). The scans are left out: they change the image size, and the
true warp is given in the original's pixels.

    python benchmarks/media_registration.py [--shoes 8] [--amplitude 0.06] [--write]

Prints a table; with ``--write`` puts it in benchmarks/RESULTS.md (section
"media registration") with the command.
"""

import argparse
import sys
import time
from pathlib import Path

import numpy as np

import sketchsoup_nb as ss
from sketchsoup_nb.datasets import MEDIA, deformed_pair, media_variant
from sketchsoup_nb.errors import SketchSoupError

ROOT = Path(__file__).resolve().parents[1]
SHOES = ROOT.parent / "shared" / "data" / "qmul_shoe_sketches"
sys.path.insert(0, str(ROOT / "benchmarks"))
#: Media that change the image size, so the true warp no longer applies.
RESIZED = {"low-resolution scan", "high-resolution scan"}
#: How far the median error of a medium may be above the as-drawn one.
TARGET = 1.15


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--shoes", type=int, default=8)
    parser.add_argument("--amplitude", type=float, default=0.06)
    parser.add_argument("--write", action="store_true")
    args = parser.parse_args(argv)
    files = ss.io.list_images(SHOES)[: args.shoes]
    pairs = [
        deformed_pair(ss.read_image(f, mode="grey"), args.amplitude, seed=k)
        for k, f in enumerate(files)
    ]
    media = [m for m in MEDIA if m not in RESIZED]
    rows, seconds = {}, {}
    for medium in media:
        errs, refused, t0 = [], 0, time.perf_counter()
        for k, pair in enumerate(pairs):
            a = media_variant(pair.original, medium, seed=k)
            b = media_variant(pair.deformed, medium, seed=k + 1000)
            try:
                space = ss.register([a, b])
            except SketchSoupError:
                refused += 1
                continue
            errs.append(pair.registration_error(space.warp_field(0, 1)))
        seconds[medium] = time.perf_counter() - t0
        rows[medium] = (errs, refused)
        print(medium, f"{np.median(errs) if errs else float('nan'):.2f} px", flush=True)
    base = float(np.median(rows["as drawn"][0]))
    lines = [
        "| medium | refused | median error px | worst pair px | ratio to as drawn | within 15 % |",
        "|---|---|---|---|---|---|",
    ]
    for medium in media:
        errs, refused = rows[medium]
        med = float(np.median(errs)) if errs else float("nan")
        worst = float(np.max(errs)) if errs else float("nan")
        lines.append(
            f"| {medium} | {refused}/{len(pairs)} | {med:.2f} | {worst:.2f} | {med / base:.2f} "
            f"| {'yes' if refused == 0 and med / base <= TARGET else 'no'} |"
        )
    total = sum(seconds.values()) / (len(media) * len(pairs))
    notes = (
        f"{len(pairs)} real shoe pairs (the first by name, each with a deformed copy at "
        f"{args.amplitude:.0%} amplitude, hatching and erasures as in `deformed_pair`); the "
        "medium applied to both drawings with different seeds; median end-point error at the "
        "ink pixels of the as-drawn original. Baseline: the as-drawn pair, same code, same run. "
        f"Mean time per registration {total:.1f} s."
    )
    print("\n".join(lines))
    print(notes)
    if args.write:
        from registration import _write_section

        extra = [a for a in (argv if argv is not None else sys.argv[1:]) if a != "--write"]
        command = " ".join(["python benchmarks/media_registration.py", *extra, "--write"])
        section = [
            "## media registration",
            "",
            f"`{command}` ({time.strftime('%Y-%m-%d')}, 2 cores).",
            "",
            *lines,
            "",
            notes,
            "",
        ]
        _write_section(
            ROOT / "benchmarks" / "RESULTS.md", "media registration", "\n".join(section)
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
