"""What the media-registration gap is made of (issue 14): the refinement's image term, varied.

Not a benchmark of a feature: the experiments behind the closing note of issue 14, kept so
they can be re-run. The pairs are those of ``benchmarks/media_registration.py`` (first
``N`` QMUL shoes, 6 % deformed copy). ``MODE`` picks the image the refinement runs on:
``base`` (the filtered sketch, as shipped), ``line`` (the centre lines), ``sat`` (ink
saturated at its median), ``localR`` (ink divided by its local peak over R px), ``projR``
(the ink gradient projected on the stroke normal, structure tensor at R sigma). ``PARAMS``
(environment, a Python dict) is passed to ``ss.register``. Media ``rim`` and ``pressure``
are the two parts of ``ballpoint`` alone.

    PARAMS="{'refine_relax': 10.0}" python benchmarks/media_registration_ablation.py \
        base "as drawn,pressure,ballpoint" 8

Prints, per medium, the median end-point error (px) and the error of every pair.
"""

import ast
import os
import sys
from pathlib import Path

import cv2
import numpy as np

import sketchsoup_nb as ss
from sketchsoup_nb.datasets import _media as media_models
from sketchsoup_nb.datasets import deformed_pair, media_variant
from sketchsoup_nb.sketch import _engine as engine_module
from sketchsoup_nb.sketch._refine import ink_pyramid

SHOES = Path(__file__).resolve().parents[2] / "shared" / "data" / "qmul_shoe_sketches"


def refinement_image(mode, filtered, centerline):
    """The image the refinement's ink pyramid is built on, for ``mode``."""
    if mode == "line":
        return 1.0 - centerline.astype(np.float32)
    ink = 1.0 - filtered
    if mode == "sat":
        return 1.0 - np.clip(ink / max(np.percentile(ink[ink > 0.05], 50), 1e-3), 0, 1)
    if mode.startswith("local"):
        r = int(mode[5:] or 3)
        disc = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * r + 1, 2 * r + 1))
        peak = cv2.GaussianBlur(cv2.dilate(ink, disc), (0, 0), r)
        level = float(np.percentile(ink[ink > 0.05], 90)) if (ink > 0.05).any() else 1.0
        return 1.0 - np.clip(ink / np.maximum(peak, 0.3 * level), 0, 1)
    return filtered


def project_on_normal(levels, sigmas, rho):
    """Each level's gradient with its component along the stroke removed (structure tensor)."""
    out = []
    for (b, gx, gy), sg in zip(levels, sigmas, strict=True):
        sxx = cv2.GaussianBlur(gx * gx, (0, 0), rho * sg)
        sxy = cv2.GaussianBlur(gx * gy, (0, 0), rho * sg)
        syy = cv2.GaussianBlur(gy * gy, (0, 0), rho * sg)
        coherence = (np.sqrt((sxx - syy) ** 2 + 4 * sxy**2) / (sxx + syy + 1e-12)) ** 2
        theta = 0.5 * np.arctan2(2 * sxy, sxx - syy)
        tx, ty = -np.sin(theta), np.cos(theta)
        along = coherence * (gx * tx + gy * ty)
        out.append((b, (gx - along * tx).astype(np.float32), (gy - along * ty).astype(np.float32)))
    return out


def patch_engine(mode):
    def pyramid(self, s):
        if s not in self._levels:
            h, w = self.shape
            sigmas = [max(0.7, r * max(h, w) / 500) for r in self.params.refine_sigmas]
            img = refinement_image(mode, self.filtered[s], self.centerlines[s])
            levels = ink_pyramid(img, sigmas)
            if mode.startswith("proj"):
                levels = project_on_normal(levels, sigmas, float(mode[4:] or 1.0))
            self._levels[s] = (sigmas, levels)
        return self._levels[s]

    engine_module.Engine._pyramid = pyramid


def rim(image, rng):
    """Ballpoint's thinner stroke alone (its faint rim dropped)."""
    return media_models._paper(np.clip((1 - image - 0.25) / 0.75, 0, 1))


def pressure(image, rng):
    """Ballpoint's pressure alone (+-15 % ink, smooth over 6 px)."""
    ink = 1 - image
    field = media_models._smooth_noise(rng, ink.shape, 6.0)
    return media_models._paper(ink * (0.85 + 0.15 * np.tanh(field)))


def render(image, medium, seed):
    name, _, options = medium.partition(":")
    if name in ("rim", "pressure"):
        return {"rim": rim, "pressure": pressure}[name](image, np.random.default_rng(seed))
    kw = {k: float(v) for k, v in (o.split("=") for o in options.split(";") if o)}
    return media_variant(image, name, seed=seed, **kw)


def main():
    mode, media = sys.argv[1], sys.argv[2].split(",")
    n = int(sys.argv[3]) if len(sys.argv) > 3 else 8
    params = ast.literal_eval(os.environ.get("PARAMS", "{}"))
    files = ss.io.list_images(SHOES)[:n]
    pairs = [
        deformed_pair(ss.read_image(f, mode="grey"), 0.06, seed=k) for k, f in enumerate(files)
    ]
    patch_engine(mode)
    for medium in media:
        errs = []
        for k, p in enumerate(pairs):
            a, b = render(p.original, medium, k), render(p.deformed, medium, k + 1000)
            space = ss.register([a, b], **params)
            errs.append(p.registration_error(space.warp_field(0, 1)))
        print(mode, medium, f"{np.median(errs):.2f}", " ".join(f"{e:.2f}" for e in errs))


if __name__ == "__main__":
    main()
