"""The loaded scene: triangle arrays for shading, materials, emitters, camera and settings.

Everything is world space, float64. Triangle-level arrays are indexed by the *global*
triangle index; ``tri_shape`` maps it to the shape, which gives material and emitter.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from ..kernels.bundles import Geo, Lights, Materials, Textures
from .camera import Camera
from .emitters import AreaEmitter, ConstantEmitter, DirectionalEmitter, EnvmapEmitter, PointEmitter, SpotEmitter

if TYPE_CHECKING:  # only an annotation; bsdfs imports scene.params, so a run-time import would be a cycle
    from ..bsdfs import BSDFKind


@dataclass
class MaterialTable:
    """All materials of a scene, grouped by BSDF kind.

    kinds : one :class:`BSDFKind` per plugin used ; mat_kind, mat_row : (nm,) int, the kind and
    the row in that kind's tables of each material ; twosided : (nm,) bool ; names : (nm,) ids.
    """

    kinds: list[BSDFKind]
    mat_kind: np.ndarray
    mat_row: np.ndarray
    twosided: np.ndarray
    names: list[str]
    #: (nm,) a ``mask``'s opacity per material (1: not masked).
    opacity: np.ndarray | None = None
    #: Per material, the textures that drive its parameters (scene.textures.Binding lists).
    bindings: list | None = None
    #: (nm,) bool: inside a mask of opacity < 1 or of a textured opacity.
    masked: np.ndarray | None = None
    #: (nm,) int: the flags (kernels.bsdf_kernels.PFLAG_*) of a bump or normal map over the
    #: material's BSDF, -1 where there is none.
    perturb: np.ndarray | None = None


#: ``max_depth: -1`` (unbounded) as a number of segments; paths end by Russian roulette long before.
UNBOUNDED_DEPTH = 1 << 30

# How a shape orients the tangent frame of anisotropic BSDFs (Mitsuba 3's dp/du of each shape).
FRAME_MESH, FRAME_SPHERE, FRAME_DISK = 0, 1, 2


@dataclass
class ShapeInfo:
    name: str
    plugin: str
    material: int
    emitter: int  # index into Scene.emitters or -1
    tri_start: int
    tri_count: int
    sphere: tuple[np.ndarray, float] | None = None
    flip: bool = False
    #: (kind, origin (3,), axis (3,)) of the tangent rule, see FRAME_MESH / FRAME_SPHERE / FRAME_DISK.
    frame: tuple | None = None
    #: (kind, world-to-object map (12,)) of the texture-coordinate rule (kernels.texture_kernels.UV_*).
    uv: tuple | None = None


@dataclass
class IntegratorSettings:
    """``path`` integrator: ``max_depth`` counts path segments (-1 = unbounded)."""

    max_depth: int = -1
    rr_depth: int = 5
    hide_emitters: bool = False

    @property
    def depth_bound(self) -> int:
        """``max_depth`` as a number of segments (-1 = unbounded -> UNBOUNDED_DEPTH): the one
        place where every integrator (base tracer, reference, path tree, training, cached) reads it."""
        return self.max_depth if self.max_depth >= 0 else UNBOUNDED_DEPTH


@dataclass
class Scene:
    source: str
    scene_dict: dict
    shapes: list[ShapeInfo]
    tri_p: np.ndarray  # (nf, 3, 3) vertex positions
    tri_n: np.ndarray  # (nf, 3, 3) unit vertex normals (flat shapes repeat the face normal)
    tri_ng: np.ndarray  # (nf, 3) unit geometric normals
    tri_area: np.ndarray  # (nf,)
    tri_shape: np.ndarray  # (nf,) int32
    tri_sphere: np.ndarray  # (nf,) bool
    materials: MaterialTable
    emitters: list[AreaEmitter | ConstantEmitter | EnvmapEmitter | PointEmitter | DirectionalEmitter | SpotEmitter]
    env: ConstantEmitter | EnvmapEmitter | None
    camera: Camera
    integrator: IntegratorSettings
    spp: int
    seed: int = 0
    warnings: list[str] = field(default_factory=list)
    dropped_triangles: int = 0
    tri_uv: np.ndarray | None = None  # (nf, 3, 2) texture coordinates of the vertices
    tri_dpdu: np.ndarray | None = None  # (nf, 3) world dp/du per face (tangent of anisotropic BSDFs)

    def __post_init__(self):
        self.shape_material = np.array([s.material for s in self.shapes], dtype=np.int64)
        self.shape_emitter = np.array([s.emitter for s in self.shapes], dtype=np.int64)
        centers = np.zeros((len(self.shapes), 3))
        radii = np.zeros(len(self.shapes))
        flips = np.zeros(len(self.shapes))
        for i, s in enumerate(self.shapes):
            if s.sphere is not None:
                centers[i], radii[i] = s.sphere
            flips[i] = -1.0 if s.flip else 1.0
        self.shape_center, self.shape_radius, self.shape_flip = centers, radii, flips
        self.shape_frame = np.array([s.frame[0] if s.frame else FRAME_MESH for s in self.shapes], dtype=np.int64)
        self.shape_frame_origin = np.array([s.frame[1] if s.frame else np.zeros(3) for s in self.shapes],
                                           dtype=np.float64).reshape(-1, 3)
        self.shape_frame_axis = np.array([s.frame[2] if s.frame else np.zeros(3) for s in self.shapes],
                                         dtype=np.float64).reshape(-1, 3)
        if self.tri_dpdu is None:
            self.tri_dpdu = self.tri_p[:, 1] - self.tri_p[:, 0]
        pts = self.tri_p.reshape(-1, 3)
        self.bounds = np.stack([pts.min(axis=0), pts.max(axis=0)]) if len(pts) else np.zeros((2, 3))
        self.extent = float(np.max(self.bounds[1] - self.bounds[0])) if len(pts) else 1.0
        # Area emitter lookup per triangle and its 1/area for MIS.
        self.tri_emitter = self.shape_emitter[self.tri_shape] if len(self.tri_shape) else np.zeros(0, int)
        self.emitter_inv_area = np.array([1.0 / e.area if isinstance(e, AreaEmitter) else 0.0
                                          for e in self.emitters])
        self.emitter_radiance = np.array([getattr(e, "radiance", np.zeros(3)) for e in self.emitters]
                                         ).reshape(-1, 3)
        self._pack_kernel_tables()

    def _pack_kernel_tables(self) -> None:
        """Flat per-material and per-emitter tables for the compiled kernels."""
        mt = self.materials
        nm = len(mt.names)
        from ..kernels.bsdf_kernels import MASK_SLOT, MASKED, NPARAM, PERTURBED, PFLAG_SLOT

        self.mat_code = np.zeros(nm, np.int64)
        self.mat_prm = np.zeros((nm, NPARAM))
        self.mat_albedo = np.zeros((nm, 3))
        self.mat_roughness = np.zeros(nm)
        self.mat_smooth = np.zeros(nm, bool)
        self.mat_delta_coat = np.zeros(nm, bool)
        self.mat_aniso = np.zeros(nm, bool)
        for m in range(nm):
            kind = mt.kinds[mt.mat_kind[m]]
            r = mt.mat_row[m]
            self.mat_code[m] = kind.code
            self.mat_prm[m] = kind.packed[r]
            if mt.opacity is not None and (mt.opacity[m] < 1.0 or (mt.masked is not None and mt.masked[m])):
                self.mat_code[m] += MASKED
                self.mat_prm[m, MASK_SLOT] = mt.opacity[m]
            if mt.perturb is not None and mt.perturb[m] >= 0:
                self.mat_code[m] += PERTURBED
                self.mat_prm[m, PFLAG_SLOT] = mt.perturb[m]
            self.mat_albedo[m] = kind.albedo_table[r]
            self.mat_roughness[m] = kind.roughness_table[r]
            self.mat_smooth[m] = kind.smooth_table[r]
            self.mat_delta_coat[m] = kind.delta_coat_table[r]
            # A map's normal is given in Mitsuba's shading frame, whose s follows dp/du.
            self.mat_aniso[m] = kind.anisotropic_table[r] or self.mat_code[m] & PERTURBED
        ne = len(self.emitters)
        self.em_type = np.zeros(ne, np.int64)
        self.em_pos = np.zeros((ne, 10))
        self.em_area = np.ones(ne)
        self.em_tri_start = np.zeros(ne, np.int64)
        self.em_tri_count = np.zeros(ne, np.int64)
        tris, cdfs = [np.zeros(0, np.int64)], [np.zeros(0)]
        start = 0
        for i, e in enumerate(self.emitters):
            if isinstance(e, AreaEmitter):
                self.em_type[i] = 0
                self.em_area[i] = e.area
                self.em_tri_start[i], self.em_tri_count[i] = start, len(e.tris)
                tris.append(e.tris)
                cdfs.append(e.cdf / e.cdf[-1])
                start += len(e.tris)
            elif isinstance(e, ConstantEmitter):
                self.em_type[i] = 1
            elif isinstance(e, EnvmapEmitter):
                self.em_type[i] = 5
                self.emitter_radiance[i] = e.radiance
            elif isinstance(e, DirectionalEmitter):
                self.em_type[i] = 3
                self.em_pos[i, :3] = -e.direction  # towards the light
                self.emitter_radiance[i] = e.irradiance
            elif isinstance(e, SpotEmitter):
                self.em_type[i] = 4
                self.em_pos[i] = [*e.position, *e.axis, np.cos(e.cutoff), np.cos(e.beam_width), e.cutoff,
                                  1.0 / (e.cutoff - e.beam_width)]
                self.emitter_radiance[i] = e.intensity
            else:
                self.em_type[i] = 2
                self.em_pos[i, :3] = e.position
                self.emitter_radiance[i] = e.intensity
        self.em_tris = np.concatenate(tris).astype(np.int64)
        self.em_cdf = np.concatenate(cdfs)
        # Argument bundles of the compiled kernels (see kernels.path_kernels.surface / sample_emitter).
        # Flat triangles (the same unit normal at the three vertices) skip the interpolation of normals.
        self.tri_flat = (np.all(self.tri_n == self.tri_n[:, :1], axis=(1, 2))
                         & (np.abs(np.linalg.norm(self.tri_n[:, 0], axis=1) - 1.0) < 1e-12))
        self.geo = Geo(tri_p=self.tri_p, tri_n=self.tri_n, tri_ng=self.tri_ng, tri_shape=self.tri_shape,
                       tri_sphere=self.tri_sphere, shape_center=self.shape_center, shape_radius=self.shape_radius,
                       shape_flip=self.shape_flip, shape_material=self.shape_material, mat_twosided=mt.twosided,
                       tri_emitter=self.tri_emitter, tri_flat=self.tri_flat, tri_dpdu=self.tri_dpdu,
                       shape_frame=self.shape_frame, shape_frame_origin=self.shape_frame_origin,
                       shape_frame_axis=self.shape_frame_axis, mat_aniso=self.mat_aniso)
        tex = self._texture_tables()
        env = self.env if isinstance(self.env, EnvmapEmitter) else None
        self.lights = Lights(env_img=np.zeros((3, 3, 3)) if env is None else env.img,
                             env_cdf=np.zeros(1) if env is None else env.cdf,
                             env_meta=np.zeros(20) if env is None else env.meta,
                             em_type=self.em_type, em_radiance=self.emitter_radiance, em_pos=self.em_pos,
                             em_area=self.em_area, em_tri_start=self.em_tri_start, em_tri_count=self.em_tri_count,
                             em_tris=self.em_tris, em_cdf=self.em_cdf,
                             etex=(tex.meta, tex.data, tex.tri_uv, tex.uv_kind, tex.to_object, tex.tri_shape))
        self.mats = Materials(code=self.mat_code, prm=self.mat_prm, smooth=self.mat_smooth, albedo=self.mat_albedo,
                              tex=tex)

    def _texture_tables(self) -> Textures:
        """The kernels' texture tables (kernels.texture_kernels); empty ones when nothing is textured."""
        from .textures import pack

        mt = self.materials
        from ..kernels.bsdf_kernels import MASKED, NPARAM, ROW_USED

        used = np.array([NPARAM if c >= MASKED else ROW_USED[int(c)] for c in self.mat_code], np.int64)
        # An area light's radiance texture goes in the same tables, its index in its em_pos[0].
        em_tex = [e.texture if isinstance(e, AreaEmitter) else None for e in self.emitters]
        mat_tex, bind, meta, data, em_idx = pack(mt.bindings if mt.bindings is not None else [[] for _ in mt.names],
                                                 used, em_tex)
        for i, e in enumerate(self.emitters):
            if isinstance(e, AreaEmitter):
                self.em_pos[i, 0] = em_idx[i]
        nt = len(self.tri_shape)
        if self.tri_uv is None:
            self.tri_uv = np.broadcast_to(np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]]), (nt, 3, 2))
        self.tri_uv = np.ascontiguousarray(self.tri_uv, dtype=np.float64)
        self.shape_uv_kind = np.array([s.uv[0] if s.uv else 0 for s in self.shapes], np.int64)
        self.shape_to_object = np.array([s.uv[1] if s.uv else np.zeros(12) for s in self.shapes],
                                        np.float64).reshape(-1, 12)
        return Textures(mat_tex=mat_tex, bind=bind, meta=meta, data=data, tri_uv=self.tri_uv,
                        uv_kind=self.shape_uv_kind, to_object=self.shape_to_object,
                        tri_shape=np.ascontiguousarray(self.tri_shape, np.int64))

    @property
    def textured(self) -> bool:
        """True when some material has a texture."""
        return self.mats.textured

    @property
    def perturbed(self) -> bool:
        """True when some material is under a bump or normal map."""
        from ..kernels.bsdf_kernels import PERTURBED

        return bool(np.any(self.mat_code & PERTURBED))

    @property
    def width(self) -> int:
        return self.camera.width

    @property
    def height(self) -> int:
        return self.camera.height

    def summary(self) -> dict:
        return {"shapes": len(self.shapes), "triangles": int(len(self.tri_shape)),
                "materials": len(self.materials.names), "emitters": len(self.emitters),
                "bounds": self.bounds.tolist(), "dropped_triangles": self.dropped_triangles}
