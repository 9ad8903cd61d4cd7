"""The neural radiance cache: encoding + MLP, trained with Adam, queried with EMA weights.

``NeuralRadianceCache.query(records)`` implements the renderer's ``RadianceCache`` protocol:
it predicts the unstylized inner expectation I(v) (n, 3) with the EMA weights.

With ``factorize`` (the default) the prediction is I = Le + max(albedo, ALBEDO_FLOOR) * net(x):
the vertex's own emission is known exactly and the albedo factor is taken out of what the network
learns (the reflectance factorization of Mueller et al. 2021, NRC, section 5), so the network
fits a function that is smooth across material boundaries. The floor keeps reflection learnable on
surfaces whose albedo AOV is (near) zero, e.g. the specular lobe of a black plastic.
"""

from __future__ import annotations

import copy
import os
import pickle

import numpy as np
import torch
from torch import nn

from nlnrc_style.errors import ConfigError

from .encodings import make_encoding
from .features import FeatureSpec
from .network import EMA, make_loss, make_mlp, parse_optimizer

DEFAULT_NETWORK = {"otype": "FullyFusedMLP", "activation": "ReLU", "output_activation": "None", "n_neurons": 64,
                   "n_hidden_layers": 4}
DEFAULT_OPTIMIZER = {"otype": "EMA", "decay": 0.95, "nested": {
    "otype": "ExponentialDecay", "decay_start": 0, "decay_interval": 50, "decay_base": 0.995,
    "nested": {"otype": "Adam", "learning_rate": 1e-3, "beta1": 0.9, "beta2": 0.99, "epsilon": 1e-8}}}
INFER_CHUNK = 1 << 16
ALBEDO_FLOOR = 0.05


class Model(nn.Module):
    def __init__(self, encoding: nn.Module, mlp: nn.Module):
        super().__init__()
        self.encoding, self.mlp = encoding, mlp

    def forward(self, x, static=None):
        enc = self.encoding(x) if static is None else self.encoding(x, static)
        return self.mlp(enc)


def _factored(net: torch.Tensor, factors) -> torch.Tensor:
    """I from the network output: offset + scale * net for ``factors`` = (scale, offset), else net."""
    return net if factors is None else factors[1] + factors[0] * net


def bf16_supported() -> bool:
    """True when this CPU runs bfloat16 matmuls natively (AMX / AVX512-BF16)."""
    try:
        flags = open("/proc/cpuinfo").read()
    except OSError:
        return False
    return "avx512_bf16" in flags or "amx_bf16" in flags


def cache_cfg(spec: FeatureSpec, encoding: dict | None = None, network: dict | None = None,
              loss: dict | None = None, optimizer: dict | None = None, factorize: bool = True,
              split_direct: bool = False) -> dict:
    """The cache settings with defaults filled in (``NeuralRadianceCache.cfg``): what a
    checkpoint stores and what a resumed run is compared against."""
    return {"encoding": encoding or spec.default_encoding(), "network": network or DEFAULT_NETWORK,
            "loss": loss or {"otype": "RelativeL2"}, "optimizer": optimizer or DEFAULT_OPTIMIZER,
            "factorize": factorize, "split_direct": split_direct}


class NeuralRadianceCache:
    """Parameters
    ----------
    spec : FeatureSpec
    encoding, network, loss, optimizer : tiny-cuda-nn JSON dicts (None = defaults)
    seed : int, parameter initialisation
    factorize : predict Le + max(albedo, ALBEDO_FLOOR) * net(x) instead of net(x)
    split_direct : predict R = I - Le - E[D], what the vertex's emission and light sampling leave
        (nlnrc_style.integrators.nrc); factorized, max(albedo, ALBEDO_FLOOR) * net(x)
    """

    def __init__(self, spec: FeatureSpec, encoding: dict | None = None, network: dict | None = None,
                 loss: dict | None = None, optimizer: dict | None = None, seed: int = 0, bfloat16: bool = False,
                 factorize: bool = True, split_direct: bool = False):
        self.spec = spec
        self.factorize = factorize
        self.split_direct = split_direct
        self.cfg = cache_cfg(spec, encoding, network, loss, optimizer, factorize, split_direct)
        torch.manual_seed(seed)
        enc = make_encoding(self.cfg["encoding"], spec.width)
        self.model = Model(enc, make_mlp(self.cfg["network"], enc.n_output_dims))
        self.ema_model = copy.deepcopy(self.model)
        o = parse_optimizer(self.cfg["optimizer"])
        self.opt_cfg = o
        self.optimizer = torch.optim.Adam(self.model.parameters(), lr=o["lr"], betas=o["betas"], eps=o["eps"],
                                          weight_decay=o["l2_reg"])
        self.loss_fn = make_loss(self.cfg["loss"])
        self.ema = EMA(self.model, o["ema"]) if o["ema"] > 0 else None
        self.step = 0
        self._ema_dirty = True
        if bfloat16 and not bf16_supported():
            raise ConfigError("bfloat16 inference needs a CPU with AVX512-BF16 or AMX", "cached.bfloat16")
        self.bfloat16 = bfloat16

    @property
    def n_inputs(self) -> int:
        return self.spec.width

    # -- training -------------------------------------------------------------------------------
    def lr(self) -> float:
        o = self.opt_cfg
        k = max(0, self.step - o["decay_start"]) // o["decay_interval"]
        return o["lr"] * o["decay_base"] ** k

    def static_features(self, x: torch.Tensor) -> torch.Tensor | None:
        """The parameter-free part of the encoding of x (see ``Composite.encode_static``), to be
        computed once and passed to :meth:`train_step` / :meth:`predict`; None if not composite."""
        enc = self.model.encoding
        return enc.encode_static(x) if hasattr(enc, "encode_static") else None

    def train_step(self, x: torch.Tensor, y: torch.Tensor, factors=None, static=None) -> float:
        """One Adam step on inputs x (b, F) and targets y (b, 3); ``factors`` = (scale, offset)
        (b, 3) each from :meth:`factors` (None: no factorization); ``static`` from
        :meth:`static_features` (None: encode everything here). Returns the loss."""
        for g in self.optimizer.param_groups:
            g["lr"] = self.lr()
        self.model.train()
        self.optimizer.zero_grad(set_to_none=True)
        loss = self.loss_fn(_factored(self.model(x, static), factors), y)
        loss.backward()
        self.optimizer.step()
        if self.ema is not None:
            self.ema.update(self.model)
        self.step += 1
        self._ema_dirty = True
        return float(loss.detach())

    # -- inference -------------------------------------------------------------------------------
    def features(self, records) -> torch.Tensor:
        return torch.from_numpy(self.spec.build(records))

    def factors(self, records) -> tuple[torch.Tensor, torch.Tensor] | None:
        """(scale, offset) float32 (n, 3): max(albedo, ALBEDO_FLOOR) and the emission (0 with
        ``split_direct``); None when the cache does not factorize."""
        if not self.factorize:
            return None
        scale = np.maximum(records.albedo, ALBEDO_FLOOR).astype(np.float32)
        le = None if self.split_direct else records.emission  # split: the renderer adds Le
        offset = np.zeros_like(scale) if le is None else np.asarray(le, np.float32)
        return torch.from_numpy(scale), torch.from_numpy(offset)

    @torch.no_grad()
    def predict(self, x: torch.Tensor, use_ema: bool = True, factors=None, static=None) -> torch.Tensor:
        """I (n, 3) for inputs x (n, F); ``factors`` and ``static`` as in :meth:`train_step`."""
        model = self.model
        if use_ema and self.ema is not None:
            if self._ema_dirty:
                self.ema.copy_to(self.ema_model)
                self._ema_dirty = False
            model = self.ema_model
        model.eval()
        outs = []
        for a in range(0, len(x), INFER_CHUNK):
            xb = x[a:a + INFER_CHUNK]
            sb = None if static is None else static[a:a + INFER_CHUNK]
            if self.bfloat16:
                with torch.autocast("cpu", dtype=torch.bfloat16):
                    outs.append(model(xb, sb).float())
            else:
                outs.append(model(xb, sb))
        return _factored(torch.cat(outs) if outs else torch.zeros((0, 3)), factors)

    def query(self, records) -> np.ndarray:
        """RadianceCache protocol: predicted I(v) (n, 3) with the EMA weights."""
        return self.predict(self.features(records), factors=self.factors(records)).numpy().astype(np.float64)

    def query_current(self, records) -> np.ndarray:
        """Prediction of the current (non-EMA) weights, used for bootstrapped targets."""
        return self.predict(self.features(records), use_ema=False,
                            factors=self.factors(records)).numpy().astype(np.float64)

    # -- checkpoints ------------------------------------------------------------------------------
    def state(self) -> dict:
        return {"model": self.model.state_dict(), "optimizer": self.optimizer.state_dict(),
                "ema": self.ema.state_dict() if self.ema is not None else None, "step": self.step,
                "spec": self.spec.to_dict(), "cache_cfg": self.cfg}

    def load_state(self, st: dict) -> None:
        self.model.load_state_dict(st["model"])
        self.optimizer.load_state_dict(st["optimizer"])
        if self.ema is not None and st["ema"] is not None:
            self.ema.load_state_dict(st["ema"])
        self.step = st["step"]
        self._ema_dirty = True


def _plain(o):
    """``o`` with numpy scalars and arrays made Python values, so that the checkpoint holds only
    what ``torch.load(weights_only=True)`` accepts (tensors, numbers, strings, containers)."""
    if isinstance(o, dict):
        return {k: _plain(v) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return type(o)(_plain(v) for v in o)
    if isinstance(o, (np.ndarray, np.generic)):
        return o.tolist()
    return o


def save_checkpoint(path: str, cache: NeuralRadianceCache, scene_hash: str, config: dict, extra: dict | None = None):
    """Write a checkpoint atomically: network, optimiser, EMA, feature spec, scene hash, config.

    Through :func:`~nlnrc_style.outputs.atomic_path`: a write that fails half-way leaves the
    previous file as it was and no temporary file (``path + ".tmp"`` was left behind)."""
    from nlnrc_style.outputs import atomic_path

    with atomic_path(path) as tmp:
        torch.save(_plain({**cache.state(), "scene_hash": scene_hash, "config": config, "extra": extra or {},
                           "format": "nlnrc-style-cache-1"}), tmp)


def _flat(o, key: str = "") -> dict:
    """Dotted keys of a nested dict / list -> leaf values (``encoding.nested[0].n_levels``)."""
    if isinstance(o, dict):
        out = {}
        for k, v in o.items():
            out.update(_flat(v, f"{key}.{k}" if key else str(k)))
        return out or {key: {}}
    if isinstance(o, (list, tuple)):
        out = {}
        for i, v in enumerate(o):
            out.update(_flat(v, f"{key}[{i}]"))
        return out or {key: []}
    return {key: o}


def cache_cfg_diff(saved: dict, current: dict, limit: int = 4) -> str:
    """What differs between two cache settings (``NeuralRadianceCache.cfg``), in one line:
    ``cache.network.n_neurons 64 -> 32, ...`` (at most ``limit`` keys, then how many more)."""
    import json

    a, b = (_flat(json.loads(json.dumps(_plain(x), default=str))) for x in (saved, current))
    keys = [k for k in dict.fromkeys([*a, *b]) if a.get(k, "<unset>") != b.get(k, "<unset>")]
    parts = [f"cache.{k} {a.get(k, '<unset>')} -> {b.get(k, '<unset>')}" for k in keys[:limit]]
    if len(keys) > limit:
        parts.append(f"and {len(keys) - limit} more")
    return ", ".join(parts)


def load_checkpoint(path: str, spec: FeatureSpec | None = None, scene_hash: str | None = None,
                    seed: int = 0, bfloat16: bool = False,
                    cache_cfg: dict | None = None) -> tuple[NeuralRadianceCache, dict]:
    """Load a checkpoint; fails with one line if it belongs to another scene or feature spec, or
    (given ``cache_cfg``, the settings of the config at hand) was made with other cache settings:
    encoding, network, loss, optimiser, factorization."""
    if not os.path.isfile(path):
        raise ConfigError("checkpoint not found", source=path)
    try:
        # Plain types and tensors only: loading a checkpoint runs no code.
        st = torch.load(path, map_location="cpu", weights_only=True)
    except pickle.UnpicklingError as e:  # objects other than tensors and plain values
        first = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
        raise ConfigError(f"cannot read checkpoint: it holds objects a checkpoint of this version does not "
                          f"(written by another program or an older nlnrc-style; retrain): {first}",
                          source=path) from None
    except Exception as e:  # corrupt or foreign file
        first = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
        raise ConfigError(f"cannot read checkpoint: {first}", source=path) from None
    if not isinstance(st, dict) or st.get("format") != "nlnrc-style-cache-1":
        raise ConfigError("not an nlnrc-style cache checkpoint", source=path)
    if scene_hash is not None and st["scene_hash"] != scene_hash:
        raise ConfigError(f"checkpoint was trained on another scene or styles (hash {st['scene_hash']}, "
                          f"this config {scene_hash})", source=path)
    saved = FeatureSpec.from_dict(st["spec"])
    if spec is not None and (saved.fields != spec.fields or not np.allclose(saved.bounds, spec.bounds)):
        raise ConfigError(f"checkpoint's cache inputs {saved.names()} (width {saved.width}) differ from this "
                          f"scene's {spec.names()} (width {spec.width})", source=path)
    c = {"split_direct": False, **st["cache_cfg"]}  # checkpoints from before the split: not split
    if cache_cfg is not None:
        diff = cache_cfg_diff(c, cache_cfg)
        if diff:
            raise ConfigError(f"the config's cache differs from the checkpoint's: {diff} (a resumed run "
                              "keeps the checkpoint's; start a new run, or undo the change)", source=path)
    cache = NeuralRadianceCache(saved, c["encoding"], c["network"], c["loss"], c["optimizer"], seed, bfloat16,
                                c.get("factorize", False), c["split_direct"])
    cache.load_state(st)
    return cache, st
