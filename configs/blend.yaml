# Mitsuba's blendbsdf under the EXR sky (configs/maps/sky.exr): gold showing through blue paint
# where the marble texture is dark (a textured weight), and a constant half-and-half blend of
# rough copper and white diffuse.
type: scene
integrator: {type: path, max_depth: 8}
sensor:
  type: perspective
  fov: 36
  to_world: {lookat: {origin: [0, 1.4, 4.2], target: [0, 0.05, 0], up: [0, 1, 0]}}
  sampler: {type: independent, sample_count: 64}
  film: {type: hdrfilm, width: 288, height: 176}
sky:
  type: envmap
  filename: maps/sky.exr
  to_world: {rotate: {axis: [0, 1, 0], angle: 100}}
floor:
  type: disk
  to_world: [{translate: [0, -0.5, 0]}, {rotate: {axis: [1, 0, 0], angle: -90}}, {scale: 4}]
  bsdf: {type: diffuse, reflectance: 0.45}
worn-paint:
  type: sphere
  center: [-0.65, 0, 0]
  radius: 0.5
  bsdf:
    type: blendbsdf
    weight: {type: bitmap, filename: textures/marble.png, to_uv: {scale: [2, 1, 1]}}
    gold: {type: roughconductor, material: Au, alpha: 0.12, distribution: ggx}
    paint: {type: roughplastic, diffuse_reflectance: [0.1, 0.25, 0.7], alpha: 0.2, distribution: ggx}
half-copper:
  type: sphere
  center: [0.65, 0, 0]
  radius: 0.5
  bsdf:
    type: blendbsdf
    weight: 0.5
    copper: {type: roughconductor, material: Cu, alpha: 0.2, distribution: ggx}
    chalk: {type: diffuse, reflectance: 0.8}
