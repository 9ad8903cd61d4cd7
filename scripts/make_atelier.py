"""Write ``configs/atelier/``: a textured still life in Mitsuba 3 XML, made for this repository and
dedicated to the public domain (CC0 1.0, ``configs/atelier/LICENSE``).

A table (wood texture) on a tiled floor before a wall, lit by the environment map
``configs/maps/sky.exr`` and a sun: a marble vase (a surface of revolution, 37k triangles, its
own uv), a gold torus knot (24k triangles), a glass ball and a checkered box. The meshes are
binary PLY files with normals and uv; the textures are those of ``scripts/make_textures.py`` plus
a wood grain written here.

    python scripts/make_atelier.py
"""

from __future__ import annotations

import os

import numpy as np
from PIL import Image

HERE = os.path.dirname(os.path.abspath(__file__))
OUT = os.path.join(HERE, "..", "configs", "atelier")


def write_ply(path: str, V: np.ndarray, N: np.ndarray, UV: np.ndarray, F: np.ndarray) -> None:
    """A binary little-endian PLY with x y z nx ny nz u v per vertex and triangle faces."""
    head = ("ply\nformat binary_little_endian 1.0\n"
            f"element vertex {len(V)}\n" + "".join(f"property float {c}\n" for c in ("x", "y", "z", "nx", "ny", "nz",
                                                                                    "u", "v"))
            + f"element face {len(F)}\nproperty list uchar int vertex_indices\nend_header\n")
    verts = np.concatenate([V, N, UV], axis=1).astype("<f4")
    faces = np.zeros(len(F), dtype=[("n", "u1"), ("i", "<i4", (3,))])
    faces["n"], faces["i"] = 3, F
    with open(path, "wb") as f:
        f.write(head.encode("ascii"))
        f.write(verts.tobytes())
        f.write(faces.tobytes())


def grid_faces(nu: int, nv: int) -> np.ndarray:
    """Two triangles per cell of an (nv + 1) x (nu + 1) vertex grid, counter-clockwise seen from
    the side the grid's normals point to (u then v)."""
    i, j = np.meshgrid(np.arange(nu), np.arange(nv))
    a = (j * (nu + 1) + i).ravel()
    b, c, d = a + 1, a + nu + 1, a + nu + 2
    return np.concatenate([np.stack([a, c, b], 1), np.stack([b, c, d], 1)])


def normals_of(V: np.ndarray, F: np.ndarray) -> np.ndarray:
    """Area-weighted vertex normals."""
    p = V[F]
    fn = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
    N = np.zeros_like(V)
    for c in range(3):
        np.add.at(N, F[:, c], fn)
    return N / np.maximum(np.linalg.norm(N, axis=1, keepdims=True), 1e-12)


def vase(nu: int = 192, nv: int = 96) -> tuple:
    """A surface of revolution about +y, height 1: u around, v up; outward normals."""
    t = np.linspace(0.0, 1.0, nv + 1)
    r = 0.22 + 0.16 * np.sin(np.pi * (1.3 * t + 0.1)) ** 2 - 0.1 * t ** 3 + 0.05 * np.exp(-((t - 0.93) / 0.05) ** 2)
    phi = np.linspace(0.0, 2 * np.pi, nu + 1)
    R, P = np.meshgrid(r, phi, indexing="ij")
    Y, _ = np.meshgrid(t, phi, indexing="ij")
    V = np.stack([R * np.cos(P), Y, -R * np.sin(P)], -1).reshape(-1, 3)
    U = np.stack(np.meshgrid(phi / (2 * np.pi), 1.0 - t, indexing="xy"), -1).reshape(-1, 2)
    F = grid_faces(nu, nv)
    N = normals_of(V, F)
    if np.einsum("ij,ij->", N[:, [0, 2]], V[:, [0, 2]]) < 0:  # make the faces and normals point outwards
        F, N = F[:, ::-1].copy(), -N
    # The seam's two columns share positions: give them one normal.
    seam = np.arange(nv + 1) * (nu + 1)
    n = N[seam] + N[seam + nu]
    N[seam] = N[seam + nu] = n / np.linalg.norm(n, axis=1, keepdims=True)
    return V, N, U, F


def torus_knot(p: int = 2, q: int = 3, nu: int = 512, nv: int = 24, tube: float = 0.07) -> tuple:
    """A (p, q) torus knot tube of radius ``tube`` (about 0.75 across): u along, v around."""
    s = np.linspace(0.0, 2 * np.pi, nu + 1)

    def curve(s):
        r = 0.25 * (2.0 + np.cos(q * s))
        return np.stack([r * np.cos(p * s), 0.25 * np.sin(q * s) * 1.4, r * np.sin(p * s)], -1)

    c = curve(s)
    dc = curve(s + 1e-4) - curve(s - 1e-4)
    tng = dc / np.linalg.norm(dc, axis=1, keepdims=True)
    ref = np.cross(tng, np.array([0.0, 1.0, 0.0]))
    n1 = ref / np.linalg.norm(ref, axis=1, keepdims=True)
    n2 = np.cross(tng, n1)
    a = np.linspace(0.0, 2 * np.pi, nv + 1)
    ring = np.cos(a)[None, :, None] * n1[:, None] + np.sin(a)[None, :, None] * n2[:, None]  # (nu+1, nv+1, 3)
    V = (c[:, None] + tube * ring).transpose(1, 0, 2).reshape(-1, 3)
    N = ring.transpose(1, 0, 2).reshape(-1, 3)
    U = np.stack(np.meshgrid(s / (2 * np.pi) * 8, a / (2 * np.pi), indexing="xy"), -1).reshape(-1, 2)
    F = grid_faces(nu, nv)
    # Orient the faces outwards (with the ring normals).
    pf = V[F]
    fn = np.cross(pf[:, 1] - pf[:, 0], pf[:, 2] - pf[:, 0])
    flip = np.einsum("ij,ij->i", fn, N[F].mean(1)) < 0
    F[flip] = F[flip][:, ::-1]
    return V, N, U, F


def wood(size: int = 256) -> np.ndarray:
    rng = np.random.default_rng(9)
    y, x = np.mgrid[0:size, 0:size] / size
    warp = 0.03 * np.sin(2 * np.pi * (3 * x + rng.uniform())) + 0.02 * np.sin(2 * np.pi * (7 * x + 1.3))
    ring = 0.5 + 0.5 * np.sin(2 * np.pi * 14 * (y + warp))
    base = np.array([0.55, 0.33, 0.17])
    img = base * (0.75 + 0.3 * ring[..., None] ** 3)
    return np.clip(img, 0, 1)


XML = """<?xml version="1.0" encoding="utf-8"?>
<!-- Atelier: a textured still life made for nlnrc-style, dedicated to the public domain (CC0 1.0,
     see LICENSE). Written by scripts/make_atelier.py. -D spp=..., -D res=... -->
<scene version="3.0.0">
    <default name="spp" value="64"/>
    <default name="res" value="320"/>

    <integrator type="path">
        <integer name="max_depth" value="8"/>
    </integrator>

    <sensor type="perspective">
        <float name="fov" value="40"/>
        <transform name="to_world">
            <lookat origin="0.3, 1.5, 4.0" target="0, 0.68, 0" up="0, 1, 0"/>
        </transform>
        <sampler type="independent"><integer name="sample_count" value="$spp"/></sampler>
        <film type="hdrfilm">
            <integer name="width" value="$res"/>
            <integer name="height" value="240"/>
            <rfilter type="box"/>
        </film>
    </sensor>

    <texture type="bitmap" id="wood_grain">
        <string name="filename" value="wood.png"/>
    </texture>
    <bsdf type="diffuse" id="wood">
        <ref name="reflectance" id="wood_grain"/>
    </bsdf>

    <emitter type="envmap">
        <string name="filename" value="../maps/sky.exr"/>
        <float name="scale" value="0.7"/>
    </emitter>
    <emitter type="directional">
        <vector name="direction" value="-0.5, -1, -0.6"/>
        <rgb name="irradiance" value="2.2, 2.05, 1.85"/>
    </emitter>

    <shape type="rectangle" id="floor">
        <transform name="to_world">
            <scale value="3"/>
            <rotate x="1" angle="-90"/>
        </transform>
        <bsdf type="diffuse">
            <texture type="bitmap" name="reflectance">
                <string name="filename" value="../textures/tiles.png"/>
                <transform name="to_uv"><scale value="4"/></transform>
            </texture>
        </bsdf>
    </shape>
    <shape type="rectangle" id="wall">
        <transform name="to_world">
            <scale x="3" y="1.6"/>
            <translate x="0" y="1.6" z="-1.2"/>
        </transform>
        <bsdf type="diffuse"><rgb name="reflectance" value="0.62, 0.6, 0.55"/></bsdf>
    </shape>

    <shape type="cube" id="tabletop">
        <transform name="to_world">
            <scale x="0.9" y="0.035" z="0.5"/>
            <translate x="0" y="0.6" z="-0.1"/>
        </transform>
        <ref id="wood"/>
    </shape>
{legs}
    <shape type="ply" id="vase">
        <string name="filename" value="vase.ply"/>
        <transform name="to_world">
            <scale value="0.55"/>
            <translate x="-0.35" y="0.635" z="-0.2"/>
        </transform>
        <bsdf type="roughplastic">
            <string name="distribution" value="ggx"/>
            <float name="alpha" value="0.12"/>
            <texture type="bitmap" name="diffuse_reflectance">
                <string name="filename" value="../textures/marble.png"/>
            </texture>
        </bsdf>
    </shape>
    <shape type="ply" id="knot">
        <string name="filename" value="knot.ply"/>
        <transform name="to_world">
            <scale value="0.42"/>
            <translate x="0.35" y="0.82" z="-0.05"/>
        </transform>
        <bsdf type="roughconductor">
            <string name="material" value="Au"/>
            <string name="distribution" value="ggx"/>
            <float name="alpha" value="0.1"/>
        </bsdf>
    </shape>
    <shape type="sphere" id="glass">
        <point name="center" x="-0.75" y="0.22" z="0.65"/>
        <float name="radius" value="0.22"/>
        <bsdf type="dielectric"><float name="int_ior" value="1.5"/></bsdf>
    </shape>
    <shape type="cube" id="box">
        <transform name="to_world">
            <scale value="0.15"/>
            <rotate y="1" angle="30"/>
            <translate x="0.75" y="0.15" z="0.6"/>
        </transform>
        <bsdf type="plastic">
            <texture type="checkerboard" name="diffuse_reflectance">
                <rgb name="color0" value="0.75, 0.12, 0.08"/>
                <rgb name="color1" value="0.85, 0.8, 0.7"/>
                <transform name="to_uv"><scale value="4"/></transform>
            </texture>
        </bsdf>
    </shape>
</scene>
"""

LEG = """    <shape type="cube" id="leg{i}">
        <transform name="to_world">
            <scale x="0.035" y="0.3" z="0.035"/>
            <translate x="{x}" y="0.3" z="{z}"/>
        </transform>
        <ref id="wood"/>
    </shape>
"""

LICENSE = """The files in this folder (atelier.xml, vase.ply, knot.ply, wood.png) were made for nlnrc-style
by scripts/make_atelier.py, as were ../textures/tiles.png and ../textures/marble.png
(scripts/make_textures.py) and ../maps/sky.exr. They are dedicated to the public domain under
CC0 1.0 Universal: https://creativecommons.org/publicdomain/zero/1.0/
"""


def main() -> None:
    os.makedirs(OUT, exist_ok=True)
    for name, mesh in (("vase.ply", vase()), ("knot.ply", torus_knot())):
        write_ply(os.path.join(OUT, name), *mesh)
        print(name, len(mesh[3]), "triangles")
    Image.fromarray((wood() * 255 + 0.5).astype(np.uint8)).save(os.path.join(OUT, "wood.png"))
    legs = "".join(LEG.format(i=i, x=x, z=z) for i, (x, z) in enumerate(
        [(-0.82, -0.52), (0.82, -0.52), (-0.82, 0.32), (0.82, 0.32)]))
    with open(os.path.join(OUT, "atelier.xml"), "w") as f:
        f.write(XML.replace("{legs}", legs))
    with open(os.path.join(OUT, "LICENSE"), "w") as f:
        f.write(LICENSE)


if __name__ == "__main__":
    main()
