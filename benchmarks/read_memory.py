"""Peak memory of reading one large 16-bit RGBA image (issue 16, item 2).

A 40-megapixel (8000 x 5000) 16-bit RGBA PNG is written to a temporary folder
and read in a fresh process per run, by

- ``sketchsoup_nb.io.read_image(path, mode=...)`` for each mode, and
- the baseline: the least any reader can do, ``cv2.imread(IMREAD_UNCHANGED)``
  then one float32 copy divided by 65535 (8 + 16 bytes per pixel), with no
  checks, no channel order and no compositing.

Reported: the process's peak resident memory above its start (ru_maxrss), in
bytes per pixel, median of ``--runs`` runs, and the ratio to the baseline.

    python benchmarks/read_memory.py [--runs 3] [--write]
"""

import argparse
import datetime
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

import cv2
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))

H, W = 5000, 8000

_CHILD = """
import resource, sys
import cv2, numpy as np
base = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
if sys.argv[2] == "baseline":
    raw = cv2.imread(sys.argv[1], cv2.IMREAD_UNCHANGED)
    out = raw.astype(np.float32)
    out /= 65535.0
else:
    from sketchsoup_nb import io
    out = io.read_image(sys.argv[1], mode=sys.argv[2])
peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - base
print(peak * 1024 / (out.shape[0] * out.shape[1]))
"""


def _image(path):
    img = np.empty((H, W, 4), np.uint16)
    img[..., 0] = np.linspace(0, 65535, W, dtype=np.uint16)[None]
    img[..., 1] = np.linspace(0, 65535, H, dtype=np.uint16)[:, None]
    img[..., 2], img[..., 3] = 30000, 65535
    img[1000:2000, 1000:3000, 3] = 20000
    cv2.imwrite(str(path), img, [cv2.IMWRITE_PNG_COMPRESSION, 1])


def _peak(path, what):
    # Import the package before measuring: its import is not the reading.
    code = "import sketchsoup_nb.io\n" + _CHILD
    out = subprocess.run(
        [sys.executable, "-c", code, str(path), what], capture_output=True, text=True, check=True
    )
    return float(out.stdout.split()[-1])


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--write", action="store_true", help="write benchmarks/RESULTS.md")
    args = ap.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "deep.png"
        _image(path)
        base = statistics.median(_peak(path, "baseline") for _ in range(args.runs))
        rows = [("baseline: cv2.imread + one float copy", base)]
        for mode in ("rgba", "rgb", "grey"):
            rows.append(
                (
                    f"read_image(mode={mode!r})",
                    statistics.median(_peak(path, mode) for _ in range(args.runs)),
                )
            )
    lines = [
        "## reading a 40-megapixel 16-bit RGBA image (issue 16)",
        "",
        f"`python benchmarks/read_memory.py --runs {args.runs} --write`, "
        f"{datetime.date.today()}, peak resident memory above the process's start, bytes "
        f"per pixel of the {W} x {H} image, median of {args.runs} runs. Before this issue "
        "read_image peaked at 44.6 (rgba), 48.6 (rgb) and 48.6 (grey) bytes per pixel "
        "(ratios 2.18, 2.37, 2.37), measured by this script on the commit before.",
        "",
        "| reader | bytes per pixel | ratio to baseline |",
        "|---|---:|---:|",
    ]
    lines += [f"| {name} | {v:.1f} | {v / base:.2f} |" for name, v in rows]
    text = "\n".join(lines) + "\n"
    print(text)
    if args.write:
        from registration import _write_section

        _write_section(ROOT / "benchmarks" / "RESULTS.md", lines[0][3:], text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
