"""Input encodings in torch, configured with tiny-cuda-nn's JSON schema (``otype``).

Identity, Frequency, TriangleWave, OneBlob, Composite and a multiresolution HashGrid. Inputs
are expected in [0, 1] (as tiny-cuda-nn assumes); each module has ``n_output_dims``.
"""

from __future__ import annotations

import math

import numpy as np
import torch
from torch import nn

from nlnrc_style.errors import ConfigError

from .hash_kernels import hash_backward, hash_forward, one_blob


class Identity(nn.Module):
    def __init__(self, n_dims: int, scale: float = 1.0, offset: float = 0.0):
        super().__init__()
        self.n_output_dims = n_dims
        self.scale, self.offset = scale, offset

    def forward(self, x):
        return x * self.scale + self.offset


class Frequency(nn.Module):
    """sin / cos of 2^l pi x for l = 0 .. n_frequencies - 1, per dimension."""

    def __init__(self, n_dims: int, n_frequencies: int = 12):
        super().__init__()
        self.n_output_dims = 2 * n_frequencies * n_dims
        self.register_buffer("freq", (2.0 ** torch.arange(n_frequencies, dtype=torch.float32)) * math.pi)

    def forward(self, x):
        a = x[..., :, None] * self.freq  # (n, d, L)
        return torch.cat([torch.sin(a), torch.cos(a)], dim=-1).flatten(1)


class TriangleWave(nn.Module):
    """Triangle waves of period 2^-l (the NRC position encoding): 1 - 2 |frac(2^l x) * 2 - 1|."""

    def __init__(self, n_dims: int, n_frequencies: int = 12):
        super().__init__()
        self.n_output_dims = n_frequencies * n_dims
        self.register_buffer("freq", 2.0 ** torch.arange(n_frequencies, dtype=torch.float32))

    def forward(self, x):
        t = x[..., :, None] * self.freq
        f = t - torch.floor(t)
        return (1.0 - 2.0 * torch.abs(2.0 * f - 1.0)).flatten(1)


class OneBlob(nn.Module):
    """Mass of a quartic (biweight) kernel of radius 1/n_bins centred at x in each of n_bins bins."""

    def __init__(self, n_dims: int, n_bins: int = 16):
        super().__init__()
        self.n_output_dims = n_bins * n_dims
        self.n_bins = n_bins
        edges = torch.arange(n_bins + 1, dtype=torch.float32) / n_bins
        self.register_buffer("lo", edges[:-1])
        self.register_buffer("hi", edges[1:])

    @staticmethod
    def _cdf(z):
        z = torch.clamp(z, -1.0, 1.0)
        return 0.5 + (15.0 / 16.0) * (z - 2.0 * z**3 / 3.0 + z**5 / 5.0)

    def forward(self, x):
        """x (n, d) -> (n, d * n_bins); compiled (cache.hash_kernels.one_blob) for float32 data."""
        if x.dtype == torch.float32 and not x.requires_grad:
            return torch.from_numpy(one_blob(x.contiguous().numpy(), self.n_bins))
        return self.forward_torch(x)

    def forward_torch(self, x):
        s = 1.0 / self.n_bins
        xe = x[..., :, None]
        return (self._cdf((self.hi - xe) / s) - self._cdf((self.lo - xe) / s)).flatten(1)


class HashGrid(nn.Module):
    """Multiresolution hash encoding (Mueller et al. 2022) with trilinear interpolation, in torch.

    Level l has resolution floor(base_resolution * per_level_scale^l); coarse levels that fit in
    the table are indexed densely, finer ones by the spatial hash of the paper."""

    PRIMES = (1, 2654435761, 805459861)

    def __init__(self, n_dims: int, n_levels: int = 8, n_features_per_level: int = 2, log2_hashmap_size: int = 15,
                 base_resolution: int = 8, per_level_scale: float = 2.0):
        super().__init__()
        if n_dims != 3:
            raise ConfigError(f"HashGrid encodes 3 dimensions, got {n_dims}", "cache.encoding")
        self.n_output_dims = n_levels * n_features_per_level
        self.n_levels, self.F, self.T = n_levels, n_features_per_level, 1 << log2_hashmap_size
        self.res = [int(math.floor(base_resolution * per_level_scale**lvl)) for lvl in range(n_levels)]
        self.tables = nn.Parameter(torch.empty(n_levels, self.T, self.F).uniform_(-1e-4, 1e-4))
        corners = torch.tensor([[(c >> k) & 1 for k in range(3)] for c in range(8)], dtype=torch.int64)
        self.register_buffer("corners", corners)
        self.register_buffer("res_t", torch.tensor(self.res, dtype=torch.float32))
        self.register_buffer("res1", torch.tensor(self.res, dtype=torch.int64) + 1)
        self.register_buffer("offs", torch.tensor([0, 1], dtype=torch.int64))
        # Coarse levels (a prefix, resolutions increase) fit in the table and are indexed densely.
        self.n_dense = sum(1 for r in self.res if (r + 1) ** 3 <= self.T)
        self.register_buffer("level_offset", torch.arange(n_levels, dtype=torch.int64) * self.T)
        self.res_np = np.array(self.res, np.int64)

    def forward(self, x):
        """x (n, 3) in [0, 1] -> (n, n_levels * F); compiled (cache.hash_kernels) for float32 data,
        :meth:`forward_torch` (the tested reference) otherwise."""
        if x.dtype == torch.float32 and not x.requires_grad:
            return _HashGridFn.apply(x, self.tables, self.res_np, self.n_dense)
        return self.forward_torch(x)

    def forward_torch(self, x):
        # All levels at once. Per level and axis only the two lattice coordinates around x are
        # formed; the 8 corner indices and trilinear weights come from broadcasting them.
        pos = x[:, None, :] * self.res_t[None, :, None]  # (n, L, 3)
        base = torch.floor(pos)
        frac = pos - base
        b = base.to(torch.int64)[..., None] + self.offs  # (n, L, 3, 2): lower / upper coordinate
        bx, by, bz = b[:, :, 0], b[:, :, 1], b[:, :, 2]  # (n, L, 2) each
        nd = self.n_dense
        parts = []
        if nd:
            r1 = self.res1[:nd][None, :, None]
            parts.append((bz[:, :nd, :, None, None] * r1[..., None, None] ** 2
                          + by[:, :nd, None, :, None] * r1[..., None, None]
                          + bx[:, :nd, None, None, :]).reshape(len(x), nd, 8))
        if nd < self.n_levels:
            hx, hy, hz = bx[:, nd:] * self.PRIMES[0], by[:, nd:] * self.PRIMES[1], bz[:, nd:] * self.PRIMES[2]
            parts.append((hz[:, :, :, None, None] ^ hy[:, :, None, :, None] ^ hx[:, :, None, None, :])
                         .reshape(len(x), self.n_levels - nd, 8))
        h = torch.remainder(torch.cat(parts, dim=1), self.T) + self.level_offset[None, :, None]
        wl = torch.stack([1.0 - frac, frac], dim=-1)  # (n, L, 3, 2)
        w = (wl[:, :, 2, :, None, None] * wl[:, :, 1, None, :, None] * wl[:, :, 0, None, None, :]).reshape(
            len(x), self.n_levels, 8)
        feat = self.tables.view(-1, self.F)[h]  # (n, L, 8, F)
        return (feat * w[..., None]).sum(2).flatten(1)


class _HashGridFn(torch.autograd.Function):
    """Hash encoding through the numba kernels; gradients for the tables only (inputs are data)."""

    @staticmethod
    def forward(ctx, x, tables, res, n_dense):
        xn = x.detach().contiguous().numpy()
        ctx.save_for_backward(x)
        ctx.res, ctx.n_dense, ctx.T = res, n_dense, tables.shape[1]
        return torch.from_numpy(hash_forward(xn, tables.detach().contiguous().numpy(), res, n_dense))

    @staticmethod
    def backward(ctx, grad_out):
        (x,) = ctx.saved_tensors
        g = hash_backward(x.contiguous().numpy(), grad_out.contiguous().to(torch.float32).numpy(), ctx.res,
                          ctx.n_dense, ctx.T)
        return None, torch.from_numpy(g), None, None


class Composite(nn.Module):
    """Encode consecutive slices of the input with nested encodings (``n_dims_to_encode`` each)."""

    def __init__(self, n_dims: int, nested: list[dict]):
        super().__init__()
        total = 0
        mods = []
        for i, cfg in enumerate(nested):
            if "n_dims_to_encode" not in cfg:
                raise ConfigError("every nested encoding needs 'n_dims_to_encode'", f"cache.encoding.nested[{i}]")
            k = int(cfg["n_dims_to_encode"])
            mods.append(make_encoding({x: y for x, y in cfg.items() if x != "n_dims_to_encode"}, k,
                                      f"cache.encoding.nested[{i}]"))
            total += k
        if total != n_dims:
            raise ConfigError(f"nested encodings cover {total} dims but the cache has {n_dims} inputs",
                              "cache.encoding")
        self.mods = nn.ModuleList(mods)
        self.splits = [int(m_cfg["n_dims_to_encode"]) for m_cfg in nested]
        self.n_output_dims = sum(m.n_output_dims for m in mods)

        # Nested encodings without parameters are fixed functions of the inputs: a trainer can
        # encode them once per batch of vertices (encode_static) and pass them to forward.
        self.is_static = [not any(True for _ in m.parameters()) for m in mods]

    @torch.no_grad()
    def encode_static(self, x) -> torch.Tensor:
        """Outputs of the parameter-free nested encodings, concatenated in order: (n, W_static)."""
        parts = torch.split(x, self.splits, dim=-1)
        outs = [m(p) for m, p, st in zip(self.mods, parts, self.is_static, strict=True) if st]
        return torch.cat(outs, dim=-1) if outs else x[:, :0]

    def forward(self, x, static: torch.Tensor | None = None):
        """x (n, n_dims) -> (n, n_output_dims); ``static`` = :meth:`encode_static` of the same x."""
        parts = torch.split(x, self.splits, dim=-1)
        if static is None:
            return torch.cat([m(p) for m, p in zip(self.mods, parts, strict=True)], dim=-1)
        out, c = [], 0
        for m, p, st in zip(self.mods, parts, self.is_static, strict=True):
            if st:
                out.append(static[:, c:c + m.n_output_dims])
                c += m.n_output_dims
            else:
                out.append(m(p))
        return torch.cat(out, dim=-1)


ENCODINGS = {"Identity": Identity, "Frequency": Frequency, "TriangleWave": TriangleWave, "OneBlob": OneBlob,
             "HashGrid": HashGrid, "Grid": HashGrid, "Composite": Composite}


def make_encoding(cfg: dict, n_dims: int, key: str = "cache.encoding") -> nn.Module:
    """Build an encoding from a tiny-cuda-nn JSON dict."""
    if not isinstance(cfg, dict) or "otype" not in cfg:
        raise ConfigError(f"expected an encoding with 'otype' (one of {', '.join(ENCODINGS)})", key)
    t = cfg["otype"]
    if t not in ENCODINGS:
        raise ConfigError(f"unknown encoding otype {t!r} (allowed: {', '.join(ENCODINGS)})", key + ".otype")
    kw = {k: v for k, v in cfg.items() if k != "otype"}
    try:
        return ENCODINGS[t](n_dims, **kw)
    except TypeError as e:
        raise ConfigError(f"bad parameters for {t}: {e}", key) from None
