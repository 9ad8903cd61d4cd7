# Depth of field: a thin-lens camera focused on the middle of three spheres.
type: scene
integrator: {type: path, max_depth: 6}
sensor:
  type: thinlens
  fov: 35
  aperture_radius: 0.08
  focus_distance: 4.0
  to_world: {lookat: {origin: [0, 0.4, 4.0], target: [0, 0, 0], up: [0, 1, 0]}}
  sampler: {type: independent, sample_count: 64}
  film: {type: hdrfilm, width: 256, height: 160}
floor:
  type: rectangle
  to_world: [{translate: [0, -0.5, 0]}, {rotate: {axis: [1, 0, 0], angle: -90}}, {scale: 6}]
  bsdf: {type: diffuse, reflectance: [0.5, 0.5, 0.45]}
near:
  type: sphere
  center: [-0.9, 0, 1.6]
  radius: 0.5
  bsdf: {type: diffuse, reflectance: [0.7, 0.2, 0.2]}
middle:
  type: sphere
  center: [0, 0, 0]
  radius: 0.5
  bsdf: {type: roughconductor, material: Cu, alpha: 0.1, distribution: ggx}
far:
  type: sphere
  center: [1.0, 0, -2.0]
  radius: 0.5
  bsdf: {type: diffuse, reflectance: [0.2, 0.3, 0.7]}
sun:
  type: point
  position: [2, 4, 3]
  intensity: [40, 38, 34]
sky:
  type: constant
  radiance: [0.3, 0.35, 0.45]
