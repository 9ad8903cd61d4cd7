"""``to_world`` transforms in Mitsuba's vocabulary -> 4x4 float64 matrices (column vectors).

Accepted forms: a 4x4 (or flat 16) row-major matrix; ``{matrix: ...}``; a single step
``{translate: [x, y, z]}``, ``{scale: s | [sx, sy, sz]}``, ``{rotate: {axis, angle}}`` (degrees,
right-handed), ``{lookat: {origin, target, up}}``; or a list of steps (or several steps in one mapping).

Steps compose like Mitsuba's Python chain ``T().translate(t).rotate(a, d).scale(s)``: left to
right by matrix product, so the last step is applied to points first (``[translate, rotate,
scale]`` = T R S: scale, then rotate, then translate). That is the *reverse* of the element
order of Mitsuba's XML ``<transform>``, where each element acts after the ones above it: the
XML ``<scale/> <rotate/> <translate/>`` is the list ``[translate, rotate, scale]``. Tested
against Mitsuba's chain and XML loader in ``tests/test_transforms_mitsuba.py``.
"""

from __future__ import annotations

import numpy as np

from ..errors import ConfigError
from .params import parse_vec3

STEP_KEYS = ("matrix", "translate", "scale", "rotate", "lookat")


def translate(t) -> np.ndarray:
    m = np.eye(4)
    m[:3, 3] = t
    return m


def scale(s) -> np.ndarray:
    return np.diag([*np.broadcast_to(np.asarray(s, dtype=np.float64), (3,)), 1.0])


def rotate(axis, angle_deg: float) -> np.ndarray:
    """Right-handed rotation by ``angle_deg`` about ``axis`` (Rodrigues).

    The axis is used as given, as Mitsuba 3 does (``Transform4f.rotate`` and the XML
    ``<rotate>`` do not normalise it): a unit axis gives a rotation, any other axis a matrix
    that also scales and shears, exactly Mitsuba's."""
    a = np.asarray(axis, dtype=np.float64)
    th = np.radians(angle_deg)
    c, s = np.cos(th), np.sin(th)
    x, y, z = a
    r = np.array([[c + x * x * (1 - c), x * y * (1 - c) - z * s, x * z * (1 - c) + y * s],
                  [y * x * (1 - c) + z * s, c + y * y * (1 - c), y * z * (1 - c) - x * s],
                  [z * x * (1 - c) - y * s, z * y * (1 - c) + x * s, c + z * z * (1 - c)]])
    m = np.eye(4)
    m[:3, :3] = r
    return m


def look_at(origin, target, up) -> np.ndarray:
    """Camera-to-world: local +z toward ``target``, +y along ``up``, x = up x z (Mitsuba)."""
    o, t, u = (np.asarray(v, dtype=np.float64) for v in (origin, target, up))
    d = t - o
    if np.linalg.norm(d) == 0.0:
        raise ValueError("origin equals target")
    z = d / np.linalg.norm(d)
    x = np.cross(u, z)
    if np.linalg.norm(x) < 1e-12:
        raise ValueError("up is parallel to the viewing direction")
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    m = np.eye(4)
    m[:3, 0], m[:3, 1], m[:3, 2], m[:3, 3] = x, y, z, o
    return m


def _matrix(value, key) -> np.ndarray:
    try:
        m = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise ConfigError("matrix must be 4x4 (or 16) numbers", key) from None
    if m.size == 16:
        m = m.reshape(4, 4)
    elif m.shape == (3, 3):
        m = np.block([[m, np.zeros((3, 1))], [np.zeros((1, 3)), np.ones((1, 1))]])
    else:
        raise ConfigError(f"matrix must be 4x4 (or 16) numbers, got shape {m.shape}", key)
    if not np.all(np.isfinite(m)):
        raise ConfigError("matrix has NaN or Inf entries", key)
    return m


def _step(name: str, value, key: str) -> np.ndarray:
    k = f"{key}.{name}"
    if name == "matrix":
        return _matrix(value, k)
    if name == "translate":
        return translate(parse_vec3(value, k))
    if name == "scale":
        s = np.asarray(value, dtype=np.float64)
        if s.shape not in ((), (3,)) or not np.all(np.isfinite(s)):
            raise ConfigError(f"scale must be a number or 3 numbers, got {value!r}", k)
        if np.any(s == 0.0):
            raise ConfigError("scale must not be 0 (degenerate geometry)", k)
        return scale(s)
    if name == "rotate":
        if not isinstance(value, dict) or set(value) - {"axis", "angle"} or "angle" not in value:
            raise ConfigError("rotate needs {axis: [x, y, z], angle: degrees}", k)
        axis = parse_vec3(value.get("axis", [0, 0, 1]), k + ".axis")
        if np.linalg.norm(axis) == 0.0:
            raise ConfigError("rotation axis must not be zero", k + ".axis")
        angle = value["angle"]
        if isinstance(angle, bool) or not isinstance(angle, (int, float)) or not np.isfinite(angle):
            raise ConfigError(f"angle must be a finite number of degrees, got {angle!r}", k + ".angle")
        return rotate(axis, float(angle))
    if name == "lookat":
        if not isinstance(value, dict) or set(value) - {"origin", "target", "up"}:
            raise ConfigError("lookat needs {origin, target, up}", k)
        for req in ("origin", "target"):
            if req not in value:
                raise ConfigError(f"lookat needs {req!r}", k)
        try:
            return look_at(parse_vec3(value["origin"], k + ".origin"), parse_vec3(value["target"], k + ".target"),
                           parse_vec3(value.get("up", [0, 1, 0]), k + ".up"))
        except ValueError as e:
            raise ConfigError(str(e), k) from None
    raise ConfigError(f"unknown transform step {name!r} (allowed: {', '.join(STEP_KEYS)})", key)


def parse_transform(value, key: str) -> np.ndarray:
    """Parse any accepted ``to_world`` form into a 4x4 matrix; errors name ``key``."""
    if value is None:
        return np.eye(4)
    if isinstance(value, dict):
        if value.get("type") == "transform":  # a Mitsuba-style wrapper
            value = {k: v for k, v in value.items() if k != "type"}
        out = np.eye(4)
        for name, v in value.items():
            out = out @ _step(name, v, key)
        return out
    if isinstance(value, (list, tuple)):
        if value and all(isinstance(s, dict) for s in value):
            out = np.eye(4)
            for i, s in enumerate(value):
                out = out @ parse_transform(s, f"{key}[{i}]")
            return out
        return _matrix(value, key)
    raise ConfigError(f"expected a matrix, a transform step or a list of steps, got {value!r}", key)


def transform_points(m: np.ndarray, p: np.ndarray) -> np.ndarray:
    """Apply 4x4 ``m`` to points (n, 3)."""
    return p @ m[:3, :3].T + m[:3, 3]


def transform_normals(m: np.ndarray, n: np.ndarray) -> np.ndarray:
    """Apply the inverse transpose of ``m`` to normals (n, 3), renormalised."""
    nt = n @ np.linalg.inv(m[:3, :3])
    ln = np.linalg.norm(nt, axis=-1, keepdims=True)
    return nt / np.where(ln > 0, ln, 1.0)
