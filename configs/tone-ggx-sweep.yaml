# Image-space hatching in rough reflections (LLaT S2 Fig. 5): five metal spheres, GGX roughness
# 0 (a perfect mirror), 0.03, 0.08, 0.18 and 0.35, stand on a hatched floor. The floor's
# hatching is an image-space pattern; each sphere reflects the floor, and the rougher the metal,
# the more the reflected pattern blurs - by transport (many paths, many lifted coordinates), not
# by a filter. The inversion leaves the closed form (mirror) for MLS, then extrapolates and falls
# back more often as the roughness grows: `report.json` counts the methods used.
description: Hatched floor reflected in five GGX metal spheres of increasing roughness.
scene:
  type: scene
  integrator: {type: path, max_depth: 5}
  sensor:
    type: perspective
    fov: 44
    to_world: {lookat: {origin: [0.0, 1.5, 6.2], target: [0.0, 0.0, 0.0], up: [0, 1, 0]}}
    film: {type: hdrfilm, width: 400, height: 200}
  floor:
    type: rectangle
    to_world: [{translate: [0, -0.45, 0]}, {rotate: {axis: [1, 0, 0], angle: -90}}, {scale: 8}]
    bsdf: {type: diffuse, reflectance: [0.55, 0.55, 0.52]}
  s0:
    type: sphere
    center: [-2.0, 0.0, 0.0]
    radius: 0.42
    bsdf: {type: conductor}
  s1:
    type: sphere
    center: [-1.0, 0.0, 0.0]
    radius: 0.42
    bsdf: {type: roughconductor, distribution: ggx, alpha: 0.03}
  s2:
    type: sphere
    center: [0.0, 0.0, 0.0]
    radius: 0.42
    bsdf: {type: roughconductor, distribution: ggx, alpha: 0.08}
  s3:
    type: sphere
    center: [1.0, 0.0, 0.0]
    radius: 0.42
    bsdf: {type: roughconductor, distribution: ggx, alpha: 0.18}
  s4:
    type: sphere
    center: [2.0, 0.0, 0.0]
    radius: 0.42
    bsdf: {type: roughconductor, distribution: ggx, alpha: 0.35}
  sun:
    type: point
    position: [-3.0, 5.0, 3.0]
    intensity: [40, 39, 37]
  sky:
    type: constant
    radiance: [0.25, 0.27, 0.3]
styles:
  hatch:
    type: image_hatching
    scale: 0.7
    grow: false
    layers:
      - {angle_deg: 30, period: 8, threshold: 0.0, width: 0.4}
      - {angle_deg: -60, period: 8, threshold: 0.6, width: 0.4}
bindings:
  - {shape: floor, style: hatch}
tone:
  max_depth: 3
exact:
  inner_samples: [4, 1]
render: {spp: 32}
