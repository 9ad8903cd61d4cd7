"""Write ``nlnrc_style/scene/data/cie1931_d65.npz``: the CIE 1931 2-degree colour matching functions
and the CIE D65 illuminant at 1 nm from 360 to 830 nm, as Mitsuba 3's RGB variants evaluate them
(its ``cie1931_xyz`` and ``cie_d65``), for :mod:`nlnrc_style.scene.spectra`. Run once with Mitsuba
installed; the renderer reads the file and never imports Mitsuba.

    python scripts/make_cie_tables.py
"""

from __future__ import annotations

import os

import numpy as np

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def main() -> None:
    import mitsuba as mi

    mi.set_variant("scalar_rgb")
    lam = np.arange(360, 831, dtype=np.float64)
    xyz = np.array([mi.cie1931_xyz(float(w)) for w in lam], np.float64)
    d65 = np.array([mi.cie_d65(float(w)) for w in lam], np.float64)
    out = os.path.join(REPO, "nlnrc_style", "scene", "data", "cie1931_d65.npz")
    os.makedirs(os.path.dirname(out), exist_ok=True)
    np.savez_compressed(out, wavelength=lam, xyz=xyz, d65=d65, y_normalization=float(mi.MI_CIE_Y_NORMALIZATION),
                        source=f"mitsuba {mi.__version__} cie1931_xyz / cie_d65")
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
