"""The compare's reference with a control variate: a cheap cache takes out most of its pixel noise.

An exact reference of a styled image is costly per camera sample (N_d inner samples each), so it
has few of them (``compare.reference_spp``, 16 in the compare configs). Where a pixel straddles
a band edge of a cel or toon style, or a silhouette, its value is then noisy: each sample lands
on one side. That noise sits under every error measured against the reference, exact's and
cached's alike, most of all at a bright light's outline (on ``cel-compare`` the raw 16-spp
reference is 0.0084 relMSE from its controlled version, and against the raw one the light's
outline held nearly all of both sides' error over all pixels).

With ``compare.reference_control`` the reference R (spp n, seed s) becomes

    R' = R - C(n, s) + C(M, s')

with C a cached render of a *control* cache trained for the purpose (its own seeds, not the
cache under test): C(n, s) from the reference's own camera samples (same seed and spp, so the
same film positions and first hits), C(M, s') from M >> n others. E[R'] = E[R] whatever the
control cache is, since E[C(n, s)] = E[C(M, s')]: a pixel of a render is the plain mean of its
own samples (each drawn from the reconstruction filter around it), i.i.d. whatever their
number. The position noise cancels in R - C(n, s) wherever the control puts its band edges
where the reference does, and C(M, s') has M samples' worth of it. What does not cancel: the
reference's own inner noise (a sample within it of an edge lands on either side), the control's
random parts other than the camera sample (the N_d continuations of styled glass or mirror
vertices), and the samples where the control's edges are elsewhere than the reference's; the
difference estimates those without bias.
"""

from __future__ import annotations

import dataclasses
import os
import tempfile
import time

import numpy as np

from nlnrc_style.errors import ConfigError
from nlnrc_style.outputs import read_exr, write_exr_channels

from .cached import cached_integrator
from .diagnostics import rel_sq
from .session import Session
from .trainer import Trainer

#: Seeds of the control cache (cache and training) and of its many-sample render, offsets from
#: the run's seed: apart from the cache under test (the run's seed) and its renders.
CONTROL_CACHE_SEED_OFFSET = 7919
CONTROL_RENDER_SEED_OFFSET = 2000


def control_session(session: Session) -> Session:
    """``session`` with the control cache's seeds (``cache.seed``, ``training.seed``); the run
    (scene, tracer, prepass results) is shared."""
    seed = session.seed + CONTROL_CACHE_SEED_OFFSET
    side = session.side.model_copy(update={
        "cache": session.side.cache.model_copy(update={"seed": seed}),
        "training": session.side.training.model_copy(update={"seed": seed})})
    return dataclasses.replace(session, side=side)


def controlled_reference(session: Session, ref_imgs: dict, spp: int, ref_seed: int, log=print
                         ) -> tuple[np.ndarray, dict]:
    """R' (H, W, 3) of the module docstring for the reference images ``ref_imgs`` (``rgb``, and
    ``depth`` when known: the first-hit depth its camera samples saw) rendered at ``spp`` with
    seed ``ref_seed``, and what the report records of it. Refuses, in one line, a reference
    whose camera samples the control render does not reproduce (another seed or spp than its
    header says)."""
    cmp = session.side.compare
    cs = control_session(session)
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory() as d:
        trainer = Trainer(cs, d)
        ci = cached_integrator(cs, trainer.cache)
        ci.warm_up()
        # The first-hit depth does not depend on the cache: checked before the training.
        probe = ci.render(spp, ref_seed).images()
        if "depth" in ref_imgs and not np.array_equal(probe["depth"].astype(np.float32), ref_imgs["depth"]):
            raise ConfigError(f"the reference's camera samples (seed {ref_seed}, {spp} spp) are not reproduced: its "
                              "first-hit depth differs from the control render's (render the reference again, or "
                              "set compare.reference_control: false)", "compare.reference_control", session.path)
        trainer.run(cmp.control_iterations, progress=False, log=lambda m: None)
        ci = cached_integrator(cs, trainer.cache)
        ci.warm_up()
        same = ci.render(spp, ref_seed).images()
        many = ci.render(cmp.control_spp, session.seed + CONTROL_RENDER_SEED_OFFSET).images()
    seconds = time.perf_counter() - t0
    raw = ref_imgs["rgb"]
    out = (raw - same["rgb"] + many["rgb"]).astype(np.float32)
    info = {"iterations": cmp.control_iterations, "spp": cmp.control_spp, "cache_seed": cs.side.cache.seed,
            "seconds": seconds, "rel_mse_raw_to_controlled": float(rel_sq(raw, out).mean())}
    log(f"reference control variate: a cache of {cmp.control_iterations} it, {cmp.control_spp} spp, {seconds:.1f} s; "
        f"relMSE of the raw reference against it {info['rel_mse_raw_to_controlled']:.5f}")
    return out, info


def write_controlled(src: str, dst: str, rgb: np.ndarray, meta: dict) -> None:
    """``dst``: the reference EXR ``src`` with R' (H, W, 3) as its R, G, B, its ``reference_*``
    header entries kept and ``meta`` added (written atomically)."""
    ch, header = read_exr(src)
    for i, c in enumerate("RGB"):
        ch[c] = np.ascontiguousarray(rgb[..., i].astype(np.float32))
    keep = {k: v for k, v in header.items() if k.startswith("reference_")}
    os.makedirs(os.path.dirname(dst) or ".", exist_ok=True)
    write_exr_channels(dst, ch, {**keep, **meta})
