"""Where config names resolve: a path, ``configs/`` here or next to the package, a built-in.

Its own module so that the run-config parser and the render job both use it without importing
each other."""

from __future__ import annotations

import os

from .errors import ConfigError

BUILTIN_DIR = os.path.join(os.path.dirname(__file__), "builtin_configs")


def builtin_configs() -> list[str]:
    return sorted(f[:-5] for f in os.listdir(BUILTIN_DIR) if f.endswith(".yaml"))


REPO_CONFIGS = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "configs")


def resolve_config_path(name: str) -> str:
    """A path as given, else ``configs/<name>.yaml`` in the working folder, else the repository's
    ``configs/`` (next to the package, so that ``render glass`` works from any folder), else a
    built-in config by name. Not found: the message says where it looked."""
    if os.path.isfile(name):
        return name
    stem = name[:-5] if name.endswith(".yaml") else name
    places = [os.path.join("configs", stem + ".yaml")]
    if os.path.abspath(REPO_CONFIGS) != os.path.abspath("configs"):
        places.append(os.path.join(REPO_CONFIGS, stem + ".yaml"))
    for cand in places + [os.path.join(BUILTIN_DIR, stem + ".yaml")]:
        if os.path.isfile(cand):
            return cand
    raise ConfigError(f"config not found (looked for {name} and {', '.join(places)}; built-ins: "
                      f"{', '.join(builtin_configs())})", source=name)
