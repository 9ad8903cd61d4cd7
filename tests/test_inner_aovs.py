"""The inner_I film channels: the unstylized I each styled camera vertex's style was applied to."""

import numpy as np

from nlnrc_style.integrators import CachedIntegrator, PathTreeIntegrator
from nlnrc_style.render import RenderOptions, resolve_run
from nlnrc_style.styles.base import luminance


class FlatCache:
    """I = 0.25 + 0.5 x albedo (no torch)."""

    def query(self, rec):
        return 0.25 + 0.5 * rec.albedo


def run():
    return resolve_run("configs/cel-compare.yaml", RenderOptions(width=12, height=12))


def test_cached_inner_i_is_the_cache_prediction_at_the_first_hit():
    r = run()
    img = CachedIntegrator(r.scene, r.tracer, r.styleset, r.cfg.exact, FlatCache(), gather=0).render(4, 1).images()
    w = img["inner_I_w"]
    I = np.stack([img[f"inner_I_{c}"] for c in "rgb"], -1)
    # Every first hit of cel-compare is a styled rough vertex (the light's material is 'white' too):
    # pixels whose sample 0 missed carry I only from the samples that hit (edge pixels).
    hit = img["shape_id"] >= 0
    assert np.all(w[~hit] < 1) and w[hit].mean() > 0.9
    full = w == 1
    # The pixel mean of I is 0.25 + 0.5 x the pixel mean albedo (the albedo AOV of the same samples).
    assert np.allclose(I[full] / w[full, None], 0.25 + 0.5 * img["albedo"][full], atol=1e-5)
    # Its luminance-square channel: the mean over the samples of lum(I)^2 >= lum(mean I)^2.
    assert np.all(img["inner_I_lum2"][full] + 1e-6 >= luminance(I[full]) ** 2)


def test_exact_inner_i_is_the_mean_of_the_inner_samples():
    r = run()
    ex = r.cfg.exact.model_copy(update={"inner_samples": [64]})
    img = PathTreeIntegrator(r.scene, r.tracer, r.styleset, ex).render(8, 2).images()
    w = img["inner_I_w"]
    full = w == 1
    assert full.mean() > 0.6 and w.mean() > 0.9  # at 12x12 many pixels straddle an edge
    I = np.stack([img[f"inner_I_{c}"] for c in "rgb"], -1)[full]
    assert np.all(np.isfinite(I)) and np.all(I >= -1e-9) and I.mean() > 0.05
    # I is an unbiased estimate: a second render with other seeds and 4x the inner samples gives
    # the same mean luminance within 5 %.
    ex2 = r.cfg.exact.model_copy(update={"inner_samples": [256]})
    img2 = PathTreeIntegrator(r.scene, r.tracer, r.styleset, ex2).render(8, 3).images()
    I2 = np.stack([img2[f"inner_I_{c}"] for c in "rgb"], -1)[full]
    assert abs(luminance(I).mean() - luminance(I2).mean()) < 0.05 * luminance(I2).mean()
