"""Sensors: ``perspective`` (pinhole), ``thinlens`` and ``orthographic`` with Mitsuba's conventions.

Camera space: +z looks at the target, +y is up, +x = up x z, so the image is not mirrored; pixel
(0, 0) is the top-left. ``fov`` is the full angle (degrees) along ``fov_axis``. Rays start at
``near_clip`` along their direction and end at ``far_clip`` (both measured along camera z).
An orthographic camera's rays are parallel to camera z and start on the near plane at camera
(x, y) in [-1, 1] x [-1/aspect, 1/aspect] (Mitsuba's; ``to_world`` scales the view).

A crop window (``hdrfilm``'s ``crop_offset_x/y``, ``crop_width/height``, as Mitsuba's) renders the
part of the full film it covers, as an image of its own size: the camera then has the crop's
width and height and an off-axis view, the full film's frustum sheared (R becomes R S, S moving
the image plane's centre to the crop's) or, orthographic, moved; every ray is the full film's
ray through the same point. Near and far clip are then measured along the unsheared camera z of
the crop's own view (a ray of the crop starts ``near_clip / cos`` away with cos the angle to the
crop's axis, not the full film's: the same up to near_clip ~ 1e-2 of the scene's size).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..warps import square_to_uniform_disk_concentric
from .rfilter import ReconstructionFilter


@dataclass
class Camera:
    to_world: np.ndarray  # (4, 4)
    width: int
    height: int
    fov: float
    fov_axis: str = "x"
    near_clip: float = 0.01
    far_clip: float = 10000.0
    aperture_radius: float = 0.0
    focus_distance: float = 1.0
    ortho: bool = False
    #: (offset x, offset y, width, height) of a crop window of the width x height film, or None.
    crop: tuple | None = None
    #: The film's reconstruction filter (Mitsuba's default: a gaussian of stddev 0.5 pixels).
    rfilter: ReconstructionFilter = field(default_factory=ReconstructionFilter)

    def __post_init__(self):
        self.R = self.to_world[:3, :3]
        self.origin = self.to_world[:3, 3].copy()
        self.forward = self.R[:, 2] / np.linalg.norm(self.R[:, 2])
        self._frustum()
        if self.crop is not None:
            self._crop(*self.crop)

    def _crop(self, cx: int, cy: int, cw: int, ch: int) -> None:
        """Make this camera the crop window's: its size, and the view of the part of the full
        film it covers (see the module's docstring)."""
        W, H = self.width, self.height
        sx = self.tan_x * (1.0 - (2.0 * cx + cw) / W)  # the crop's centre on the image plane
        sy = self.tan_y * (1.0 - (2.0 * cy + ch) / H)
        self.tan_x, self.tan_y = self.tan_x * cw / W, self.tan_y * ch / H
        self.width, self.height = cw, ch
        if self.ortho:
            self.origin = self.origin + self.R[:, 0] * sx + self.R[:, 1] * sy
        else:
            self.R = self.R @ np.array([[1.0, 0.0, sx], [0.0, 1.0, sy], [0.0, 0.0, 1.0]])

    def _frustum(self) -> None:
        aspect = self.width / self.height
        if self.ortho:  # half extents of the view in camera units
            self.tan_x, self.tan_y = 1.0, 1.0 / aspect
            return
        axis = self.fov_axis
        if axis == "smaller":
            axis = "y" if aspect > 1.0 else "x"
        elif axis == "larger":
            axis = "x" if aspect > 1.0 else "y"
        t = np.tan(np.radians(self.fov) / 2.0)
        if axis == "x":
            self.tan_x, self.tan_y = t, t / aspect
        elif axis == "y":
            self.tan_x, self.tan_y = t * aspect, t
        else:  # diagonal
            d = np.hypot(aspect, 1.0)
            self.tan_x, self.tan_y = t * aspect / d, t / d

    def generate_rays(self, fx: np.ndarray, fy: np.ndarray, lens: np.ndarray | None):
        """Primary rays through film positions.

        fx, fy : (n,) in [0, 1], film position (0 = left / top) ; lens : (n, 2) in [0, 1)^2 or None.
        Returns ``(o, d, tmax)``: origins (n, 3), unit directions (n, 3), (n,) max distances.
        """
        n = len(fx)
        x = (1.0 - 2.0 * fx) * self.tan_x
        y = (1.0 - 2.0 * fy) * self.tan_y
        if self.ortho:
            o = np.stack([x, y, np.full(n, self.near_clip)], axis=-1) @ self.R.T + self.origin
            return o, np.broadcast_to(self.forward, (n, 3)).copy(), np.full(n, self.far_clip - self.near_clip)
        d_cam = np.stack([x, y, np.ones(n)], axis=-1)
        o_cam = np.zeros((n, 3))
        if self.aperture_radius > 0.0 and lens is not None:
            p = self.aperture_radius * square_to_uniform_disk_concentric(lens)
            o_cam[:, :2] = p
            d_cam = d_cam * self.focus_distance - o_cam  # through the focal-plane point
        inv_len = 1.0 / np.linalg.norm(d_cam, axis=-1)
        d_cam *= inv_len[:, None]
        inv_z = 1.0 / d_cam[:, 2]
        near_t = self.near_clip * inv_z
        o = o_cam @ self.R.T + self.origin
        d = d_cam @ self.R.T
        d /= np.linalg.norm(d, axis=-1, keepdims=True)
        o = o + d * near_t[:, None]
        return o, d, self.far_clip * inv_z - near_t

    def film_points(self, pixel: np.ndarray, jx: np.ndarray, jy: np.ndarray) -> np.ndarray:
        """Film positions (n, 2) in pixels of samples of flat pixel indices ``pixel`` (n,) with
        film uniforms ``jx``, ``jy`` (n,): the pixel's corner plus the filter's jitter (as the
        camera kernels place them)."""
        pixel = np.asarray(pixel)
        col, row = pixel % self.width, pixel // self.width
        return np.stack([col + self.rfilter.jitter(jx, col, self.width),
                         row + self.rfilter.jitter(jy, row, self.height)], axis=-1)

    def project(self, p: np.ndarray) -> np.ndarray:
        """Film positions (n, 2) in pixels (x right, y down) of world points p (n, 3) seen through
        the lens centre: the inverse of :meth:`generate_rays` without a lens sample (points
        behind the camera get non-finite values)."""
        c = (p - self.origin) @ np.linalg.inv(self.R).T
        z = c[:, 2] if not self.ortho else np.ones(len(c))
        fx = 0.5 * (1.0 - c[:, 0] / (z * self.tan_x))
        fy = 0.5 * (1.0 - c[:, 1] / (z * self.tan_y))
        return np.stack([fx * self.width, fy * self.height], axis=-1)

    @property
    def kernel_aperture(self) -> float:
        """The ``aperture`` the camera kernels take: the lens radius, or -1 for orthographic."""
        return -1.0 if self.ortho else self.aperture_radius

    def depth(self, p: np.ndarray) -> np.ndarray:
        """Camera-space depth (distance along the view axis) of world points (n, 3)."""
        return (p - self.origin) @ self.forward
