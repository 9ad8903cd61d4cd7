"""MLP, loss and optimiser from tiny-cuda-nn's JSON schema.

* network: ``{otype: FullyFusedMLP | CutlassMLP, n_neurons, n_hidden_layers, activation: ReLU,
  output_activation: None}``; no biases (as the fused MLPs);
* loss: ``{otype: RelativeL2 | RelativeL2Luminance | L2}``, denominator detached (tcnn's relative_l2.h);
* optimizer: ``{otype: EMA, decay, nested: {otype: ExponentialDecay, decay_start, decay_interval,
  decay_base, nested: {otype: Adam, learning_rate, beta1, beta2, epsilon, l2_reg}}}``.
"""

from __future__ import annotations

import torch
from torch import nn

from nlnrc_style.errors import ConfigError

ACTIVATIONS = {"ReLU": nn.ReLU, "LeakyReLU": nn.LeakyReLU, "Sigmoid": nn.Sigmoid, "Tanh": nn.Tanh, "None": None}
LUMA = (0.299, 0.587, 0.114)


def make_mlp(cfg: dict, n_input: int, n_output: int = 3) -> nn.Sequential:
    t = cfg.get("otype", "FullyFusedMLP")
    if t not in ("FullyFusedMLP", "CutlassMLP", "MLP"):
        raise ConfigError(f"unknown network otype {t!r} (allowed: FullyFusedMLP, CutlassMLP)", "cache.network.otype")
    n, h = int(cfg.get("n_neurons", 64)), int(cfg.get("n_hidden_layers", 4))
    act = ACTIVATIONS.get(cfg.get("activation", "ReLU"), "bad")
    out_act = ACTIVATIONS.get(str(cfg.get("output_activation", "None")), "bad")
    if act == "bad" or act is None:
        raise ConfigError(f"unknown activation {cfg.get('activation')!r}", "cache.network.activation")
    if out_act == "bad":
        raise ConfigError(f"unknown output_activation {cfg.get('output_activation')!r}",
                          "cache.network.output_activation")
    layers: list[nn.Module] = []
    width = n_input
    for _ in range(h):
        layers += [nn.Linear(width, n, bias=False), act()]
        width = n
    layers.append(nn.Linear(width, n_output, bias=False))
    if out_act is not None:
        layers.append(out_act())
    return nn.Sequential(*layers)


def relative_l2(pred: torch.Tensor, target: torch.Tensor, eps: float = 0.01) -> torch.Tensor:
    """mean (pred - target)^2 / (pred^2 + eps), the denominator treated as a constant."""
    return ((pred - target) ** 2 / (pred.detach() ** 2 + eps)).mean()


def relative_l2_luminance(pred: torch.Tensor, target: torch.Tensor, eps: float = 0.01) -> torch.Tensor:
    """NRC's variant: the denominator is the squared luminance of the (detached) prediction."""
    lum = pred.detach() @ torch.tensor(LUMA, dtype=pred.dtype)
    return ((pred - target) ** 2 / (lum[:, None] ** 2 + eps)).mean()


def l2(pred: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """mean (pred - target)^2: every vertex weighs alike, whatever its brightness."""
    return ((pred - target) ** 2).mean()


LOSSES = {"RelativeL2": relative_l2, "RelativeL2Luminance": relative_l2_luminance, "L2": l2}


def make_loss(cfg: dict):
    t = cfg.get("otype", "RelativeL2")
    if t not in LOSSES:
        raise ConfigError(f"unknown loss otype {t!r} (allowed: {', '.join(LOSSES)})", "cache.loss.otype")
    return LOSSES[t]


def parse_optimizer(cfg: dict) -> dict:
    """Flatten the nested tcnn optimiser dict into Adam / decay / EMA settings."""
    out = {"lr": 1e-3, "betas": (0.9, 0.99), "eps": 1e-8, "l2_reg": 0.0, "decay_base": 1.0, "decay_interval": 1,
           "decay_start": 0, "ema": 0.0}
    cur, key = cfg, "cache.optimizer"
    while cur is not None:
        t = cur.get("otype")
        if t == "EMA":
            out["ema"] = float(cur.get("decay", 0.95))
        elif t == "ExponentialDecay":
            out["decay_base"] = float(cur.get("decay_base", 0.995))
            out["decay_interval"] = int(cur.get("decay_interval", 50))
            out["decay_start"] = int(cur.get("decay_start", 0))
        elif t == "Adam":
            out["lr"] = float(cur.get("learning_rate", 1e-3))
            out["betas"] = (float(cur.get("beta1", 0.9)), float(cur.get("beta2", 0.99)))
            out["eps"] = float(cur.get("epsilon", 1e-8))
            out["l2_reg"] = float(cur.get("l2_reg", 0.0))
        else:
            raise ConfigError(f"unknown optimizer otype {t!r} (allowed: EMA, ExponentialDecay, Adam)", key + ".otype")
        cur = cur.get("nested")
        key += ".nested"
    return out


class EMA:
    """Exponential moving average of parameters with bias correction: w_ema = acc / (1 - decay^t)."""

    def __init__(self, module: nn.Module, decay: float):
        self.decay = decay
        self.t = 0
        self.acc = [torch.zeros_like(p) for p in module.parameters()]

    @torch.no_grad()
    def update(self, module: nn.Module) -> None:
        self.t += 1
        for a, p in zip(self.acc, module.parameters(), strict=True):
            a.mul_(self.decay).add_(p.detach(), alpha=1.0 - self.decay)

    @torch.no_grad()
    def copy_to(self, module: nn.Module) -> None:
        corr = 1.0 - self.decay**self.t if self.t else 1.0
        for a, p in zip(self.acc, module.parameters(), strict=True):
            p.copy_(a / corr)

    def state_dict(self) -> dict:
        return {"decay": self.decay, "t": self.t, "acc": [a.clone() for a in self.acc]}

    def load_state_dict(self, d: dict) -> None:
        self.decay, self.t = d["decay"], d["t"]
        for a, b in zip(self.acc, d["acc"], strict=True):
            a.copy_(b)
