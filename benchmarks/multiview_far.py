"""The outer pair of N views on a turntable: direct, chained, and with the far-view options.

For each view step and object of ``benchmarks/multiview.py``, N views
(``synthetic_sketches(kind, views=N, view_step=step)``, 256 px) are registered
together, once with the paper's pipeline (the default) and once with
``refine_matches=False, refine_from_chain=1``; the pair (0, N - 1), (N - 1) steps
apart, is scored at its ground-truth correspondences with its direct warp
(``warp_field(0, N - 1, chained=False)``) and with the warp ``warp_field``
chooses (chained through the views between when that aligns the ink better).
The baseline is the direct warp of the default registration.

    python benchmarks/multiview_far.py [--views 4] [--steps 10 20] [--quick] [--write]
"""

import argparse
import sys
import time
from pathlib import Path

import numpy as np

import sketchsoup_nb as ss
from sketchsoup_nb.datasets import endpoint_error, synthetic_sketches

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))

from multiview import OBJECTS, QUICK_OBJECTS, SIZE  # noqa: E402

OPTIONS = {"refine_matches": False, "refine_from_chain": 1}


def run_object(kind, seed, step, views):
    """Errors of the outer pair: {name: px}, and the registration times."""
    data = synthetic_sketches(kind, views=views, size=SIZE, view_step=step, seed=seed)
    c = data.correspondences(0, views - 1)
    out, seconds = {}, {}
    for name, options in (("default", {}), ("options", OPTIONS)):
        t0 = time.perf_counter()
        space = ss.register(data.images, **options)
        seconds[name] = time.perf_counter() - t0
        for chained in (False, True):
            field = space.warp_field(0, views - 1, chained=chained)
            key = f"{name}, {'chained' if chained else 'direct'}"
            out[key] = endpoint_error(field, c[:, :2], c[:, 2:])
    out["identity"] = endpoint_error(np.zeros(data.images[0].shape + (2,)), c[:, :2], c[:, 2:])
    return out, seconds


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--views", type=int, default=4)
    ap.add_argument("--steps", type=int, nargs="+", default=[10, 20])
    ap.add_argument("--quick", action="store_true", help="2 objects per step instead of 8")
    ap.add_argument("--write", action="store_true", help="put the table in RESULTS.md")
    args = ap.parse_args(argv)
    objects = QUICK_OBJECTS if args.quick else OBJECTS
    names = ["identity", "default, direct", "default, chained", "options, direct"]
    names.append("options, chained")
    lines = [
        "| step | outer pair apart | " + " | ".join(names) + " | best / default direct "
        "| register s (default, options) |",
        "|---|---|" + "---|" * (len(names) + 2),
    ]
    for step in args.steps:
        rows, secs = [], []
        for kind, seed in objects:
            errs, sec = run_object(kind, seed, step, args.views)
            rows.append(errs)
            secs.append(sec)
            print(
                f"   {step} {kind} {seed}", {k: round(v, 2) for k, v in errs.items()}, flush=True
            )
        med = {k: float(np.median([r[k] for r in rows])) for k in names}
        best = min(med[k] for k in names[1:])
        t = [float(np.median([s[k] for s in secs])) for k in ("default", "options")]
        lines.append(
            f"| {step} deg | {(args.views - 1) * step} deg | "
            + " | ".join(f"{med[k]:.2f}" for k in names)
            + f" | {best / med['default, direct']:.2f} | {t[0]:.1f}, {t[1]:.1f} |"
        )
        print(lines[-1], flush=True)
    command = f"python benchmarks/multiview_far.py --views {args.views} --steps " + " ".join(
        map(str, args.steps)
    )
    command += " --quick" if args.quick else ""
    text = "\n".join(
        [
            "## multiview far pairs (issue 18)",
            "",
            f"`{command} --write` ({time.strftime('%Y-%m-%d')}, 2 cores). {len(objects)} objects "
            f"per step, {args.views} views {SIZE} px registered together; median over the "
            "objects of the median end-point error (px) of the outer pair (0, N - 1) at its "
            "ground-truth correspondences. 'default': the paper's pipeline; 'options': "
            "`refine_matches=False, refine_from_chain=1`; 'direct': `warp_field(0, N - 1, "
            "chained=False)`; 'chained': the warp `warp_field` chooses. Baseline: default, "
            "direct.",
            "",
            *lines,
        ]
    )
    print(text)
    if args.write:
        from registration import _write_section

        _write_section(ROOT / "benchmarks" / "RESULTS.md", text.splitlines()[0][3:], text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
