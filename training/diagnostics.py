"""Where a cached render's error comes from: the cached I against the reference's I.

A styled pixel's error has two causes: the I that g is applied to is off (the cache's bias, or
the noise of an exact render's N_d-sample estimate), and g turns that I error into an image
error, little on a smooth ramp, a whole band where a cel or toon step is crossed. The renders
write the unstylized I at their styled camera vertices (the ``inner_I_*`` film channels of
:data:`~nlnrc_style.integrators.path_tree.INNER_I_AOVS`); from them this module makes

* ``bias``: the pixel mean of the render's I minus the reference's (H, W, 3),
* ``variance``: the variance of I's luminance over the pixel's samples (H, W),
* ``amplification``: styled error / I error per pixel, how much the style magnifies an error in I,

and sums the errors per region (each shape seen at the first hit, and the band-edge pixels where
the style amplifies the I error most). All maps are over the pixels whose every sample had an I
(``inner_I_w`` = 1); errors are relative: (x - ref)^2 / (ref^2 + 0.01), the mean over channels.
"""

from __future__ import annotations

import numpy as np

EPS = 1e-2
#: Pixels whose styled error is at least this many times their I error count as band edges.
EDGE_AMPLIFICATION = 3.0
LUM = np.array([0.2126, 0.7152, 0.0722])


def rel_sq(x: np.ndarray, ref: np.ndarray) -> np.ndarray:
    """(H, W) relative squared error, the mean over channels of (x - ref)^2 / (ref^2 + 0.01)."""
    return np.mean((x - ref) ** 2 / (ref**2 + EPS), axis=-1)


def inner_maps(imgs: dict) -> dict | None:
    """The render's I at its styled camera vertices: ``I`` (H, W, 3), the mean over the samples
    that had one; ``variance`` (H, W) of its luminance over those samples; ``weight`` (H, W), the
    fraction of the samples that had one. None when the render wrote no such channels."""
    if "inner_I_w" not in imgs:
        return None
    w = np.asarray(imgs["inner_I_w"], np.float64)
    d = np.where(w > 0, w, 1.0)
    I = np.stack([imgs[f"inner_I_{c}"] for c in "rgb"], axis=-1) / d[..., None]
    mean_sq = np.asarray(imgs["inner_I_lum2"], np.float64) / d
    var = np.maximum(mean_sq - (I @ LUM) ** 2, 0.0)
    return {"I": I, "variance": np.where(w > 0, var, 0.0), "weight": w}


def i_diagnosis(render: dict, ref: dict, styled_img: np.ndarray, ref_img: np.ndarray) -> dict | None:
    """Maps of one render's I against the reference's (both from :func:`inner_maps`), with its
    styled image and the reference image (H, W, 3): ``mask`` (H, W) of the pixels compared,
    ``bias`` (H, W, 3), ``i_err`` and ``styled_err`` (H, W, relative squared errors),
    ``amplification`` (H, W, styled_err / i_err where i_err > 0) and ``variance``. None when
    either side has no I channels or no pixel is covered."""
    if render is None or ref is None:
        return None
    mask = (render["weight"] > 0.999) & (ref["weight"] > 0.999)
    if not mask.any():
        return None
    bias = np.where(mask[..., None], render["I"] - ref["I"], 0.0)
    i_err = np.where(mask, rel_sq(render["I"], ref["I"]), 0.0)
    s_err = rel_sq(styled_img, ref_img)
    amp = np.where(mask & (i_err > 0), s_err / np.where(i_err > 0, i_err, 1.0), 0.0)
    return {"mask": mask, "bias": bias, "i_err": i_err, "styled_err": s_err, "amplification": amp,
            "variance": np.where(mask, render["variance"], 0.0)}


def summary(d: dict) -> dict:
    """Scalars of a diagnosis: the I error (relMSE of I over the compared pixels), the mean bias
    of I's luminance relative to the reference's, the mean variance, and the share of the styled
    error on those pixels that sits on band edges (amplification >= EDGE_AMPLIFICATION)."""
    m = d["mask"]
    s = d["styled_err"][m]
    edge = d["amplification"][m] >= EDGE_AMPLIFICATION
    return {"pixels": int(m.sum()), "i_rel_mse": float(d["i_err"][m].mean()),
            "i_mean_bias_lum": float((d["bias"][m] @ LUM).mean()),
            "i_variance": float(d["variance"][m].mean()), "styled_rel_mse": float(s.mean()),
            "edge_pixels": float(edge.mean()), "edge_error_share": float(s[edge].sum() / max(s.sum(), 1e-30))}


def regions(shape_id: np.ndarray, names: list[str], kinds: list[str], roughness: list[float],
            errs: dict[str, np.ndarray], diag: dict | None, apart: np.ndarray | None = None,
            apart_name: str = "beside a seen emitter") -> list[dict]:
    """Per shape seen at the first hit (``shape_id`` (H, W) of the reference, -1 for a miss):
    pixels, each render's styled relMSE over them (``errs``: label -> (H, W) relative squared
    error) and its share of that render's image error, and the cached I's relMSE and mean
    luminance bias there (from ``diag``). The pixels of ``apart`` (H, W) bool form a region of
    their own (``apart_name``) and leave the shapes'. Rows sorted by the cached render's error share."""
    out = []
    total = {k: max(float(e.sum()), 1e-30) for k, e in errs.items()}
    apart = np.zeros(shape_id.shape, bool) if apart is None else apart
    groups = [(sid, (shape_id == sid) & ~apart) for sid in np.unique(shape_id)]
    if apart.any():
        groups.append((None, apart))
    for sid, m in groups:
        if not m.any():
            continue
        row = {"region": apart_name if sid is None else "background" if sid < 0 else names[sid],
               "material": "" if sid is None or sid < 0 else f"{kinds[sid]}, roughness {roughness[sid]:.2f}",
               "pixels": int(m.sum())}
        for k, e in errs.items():
            row[f"{k}_rel_mse"] = float(e[m].mean())
            row[f"{k}_share"] = float(e[m].sum() / total[k])
        if diag is not None:
            dm = m & diag["mask"]
            row["cached_i_rel_mse"] = float(diag["i_err"][dm].mean()) if dm.any() else None
            row["cached_i_bias_lum"] = float((diag["bias"][dm] @ LUM).mean()) if dm.any() else None
        out.append(row)
    key = next((f"{k}_share" for k in errs if k.startswith("cached")), None)
    if key:
        out.sort(key=lambda r: -r[key])
    return out
