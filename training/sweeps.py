"""``--sweep KEY=V1,V2,...``: one render or compare per value (per combination, when several keys
are swept), each a ``--set KEY=V`` on top of the command's own ``--set`` pairs.

The values are a YAML flow list without its brackets, so a value may itself be a list:
``--sweep styles.cel.levels=[0.1,0.5,0.9],[0.2,0.6,1.0]``. Every variant is resolved before the
first one runs (a bad value fails in one line before any work or any Ray task), and the
variants' outputs go to one folder with a ``sweep.json`` index.
"""

from __future__ import annotations

import itertools
import re

import yaml

from nlnrc_style.errors import ConfigError


def parse_sweeps(items: list[str], sets: dict) -> list[dict]:
    """The variants of ``--sweep`` arguments ``items``: a list of ``{key: value}`` override dicts,
    the cartesian product of the swept keys in the order given (``[{}]`` without sweeps). A key
    also given with ``--set`` (``sets``) or swept twice is refused."""
    axes = []
    for p in items or []:
        key, sep, rhs = p.partition("=")
        key = key.strip()
        if not sep or not key:
            raise ConfigError(f"expected KEY=V1,V2,..., got {p!r}", "--sweep")
        try:
            values = yaml.safe_load(f"[{rhs}]")
        except yaml.YAMLError:
            raise ConfigError(f"cannot parse the values {rhs!r} (a comma-separated YAML list)", key,
                              "--sweep") from None
        if not values:
            raise ConfigError("needs one or more values", key, "--sweep")
        if key in sets:
            raise ConfigError("is given with --set too: sweep it or set it, not both", key, "--sweep")
        if any(key == k for k, _ in axes):
            raise ConfigError("is swept twice", key, "--sweep")
        axes.append((key, values))
    if not axes:
        return [{}]
    return [dict(zip([k for k, _ in axes], combo, strict=True)) for combo in itertools.product(*[v for _, v in axes])]


def slug(index: int, variant: dict) -> str:
    """A file-name-safe name of variant ``index``: ``03-key-value_key-value``."""
    parts = []
    for k, v in variant.items():
        text = yaml.safe_dump(v, default_flow_style=True, width=1 << 20).strip().removesuffix("...").strip()
        text = re.sub(r"[^A-Za-z0-9.-]+", "_", text).strip("_")
        parts.append(f"{k.split('.')[-1]}-{text}")
    body = re.sub(r"[^A-Za-z0-9._-]+", "_", "_".join(parts)).strip("_")[:80]
    return f"{index:02d}-{body}" if body else f"{index:02d}"
