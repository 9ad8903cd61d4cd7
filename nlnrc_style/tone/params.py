"""The run config's ``tone:`` section: how anchors are made and how a vertex is inverted (S2.3)."""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, ConfigDict, Field, model_validator

#: Local fits (kernels.tone_fit method codes, in order).
FIT_METHODS = ("mls_linear", "mls_quadratic", "mls_mixed", "barycentric", "moebius", "mvc", "nearest")
#: Candidate orderings (S2.2.2): angular d_L, minimum (ray) distance d_m, plane distance d_P.
DISTANCES = ("angular", "minimum", "plane")
#: Chart planes (S2.2.2): facing the incoming direction v, or the surface's tangent plane.
CHARTS = ("incoming", "normal")


class ToneConfig(BaseModel):
    """Anchor prepass and inversion settings; defaults are the paper's choices (S2.3)."""

    model_config = ConfigDict(extra="forbid", frozen=True)
    #: Mirror-reflection projection paths per pixel (stratified in the pixel).
    anchors_per_pixel: int = Field(1, ge=1, le=64)
    #: Vertices per projection path (anchor depths 0 .. max_depth - 1); deeper vertices of real
    #: paths have no compatible prefix and take the first-edge fallback.
    max_depth: int = Field(4, ge=1, le=12)
    #: Also follow the refraction branch on transmissive surfaces (dielectrics).
    refraction: bool = True
    #: On a dielectric the mirror and refraction branches carry the Fresnel shares F and 1 - F of
    #: the projection path's weight (multiplied along the path; every other surface passes it on
    #: whole). A branch whose weight falls below this is not followed: a real path takes that
    #: branch with about that probability, so its anchors would serve almost no query, and chains
    #: of internal reflections no longer double the rays at every glass hit. 0 follows them all.
    min_branch_weight: float = Field(0.01, ge=0.0, le=1.0)
    #: Largest image distance (pixels at ``reference_width``) between a candidate's image
    #: coordinate and the query path's own pixel (512 px at 1920 wide in the paper).
    search_radius: float = Field(512.0, gt=0)
    reference_width: int = Field(1920, ge=1)
    #: Candidates the fit uses (the nearest by ``distance``).
    candidates: int = Field(12, ge=1, le=64)
    method: Literal[FIT_METHODS] = "mls_linear"
    distance: Literal[DISTANCES] = "angular"
    chart: Literal[CHARTS] = "incoming"
    #: Anchors per leaf of a prefix node's image-space hierarchy.
    leaf_size: int = Field(8, ge=1, le=256)
    #: Invert directly seen and camera-specular vertices in closed form (False: by the fit, as
    #: every other vertex; for studies of the fit against a known answer).
    closed_form: bool = True
    #: Film region (x0, y0, x1, y1, fractions of width and height) whose pixels trace anchors;
    #: the default is the whole film (a smaller one studies extrapolation, S2 Fig. 2).
    anchor_region: tuple[float, float, float, float] = (0.0, 0.0, 1.0, 1.0)

    @model_validator(mode="after")
    def _region(self):
        x0, y0, x1, y1 = self.anchor_region
        if not (0.0 <= x0 < x1 <= 1.0 and 0.0 <= y0 < y1 <= 1.0):
            raise ValueError("anchor_region must be (x0, y0, x1, y1) with 0 <= x0 < x1 <= 1 and 0 <= y0 < y1 <= 1")
        return self

    def radius_px(self, width: int) -> float:
        """The search radius in pixels of a film ``width`` pixels wide."""
        return self.search_radius * width / self.reference_width
