# Normal and bump maps (Mitsuba's normalmap and bumpmap) on hammered copper under the EXR sky
# (configs/maps/sky.exr): the same rough copper plain (left), under the normal map
# textures/hammered-normals.png (middle) and under the bump map of the same surface's heights,
# textures/hammered-heights.png (right); the back panel is a rough plastic under the normal map,
# the floor's tiles a plain texture.
type: scene
integrator: {type: path, max_depth: 8}
sensor:
  type: perspective
  fov: 40
  to_world: {lookat: {origin: [0, 1.6, 5.0], target: [0, 0.1, 0.0], up: [0, 1, 0]}}
  sampler: {type: independent, sample_count: 64}
  film: {type: hdrfilm, width: 320, height: 200}
sky:
  type: envmap
  filename: maps/sky.exr
  to_world: {rotate: {axis: [0, 1, 0], angle: 100}}
floor:
  type: rectangle
  to_world: [{translate: [0, -0.5, 0]}, {rotate: {axis: [1, 0, 0], angle: -90}}, {scale: 4}]
  bsdf:
    type: roughplastic
    diffuse_reflectance: {type: bitmap, filename: textures/tiles.png, to_uv: {scale: 4}}
    alpha: 0.3
    distribution: ggx
panel:
  type: rectangle
  to_world: [{translate: [0, 0.6, -1.4]}, {scale: [2.4, 1.1, 1]}]
  bsdf:
    type: normalmap
    normalmap: {type: bitmap, filename: textures/hammered-normals.png, raw: true, to_uv: {scale: [2.2, 1, 1]}}
    bsdf: {type: roughplastic, diffuse_reflectance: [0.18, 0.32, 0.45], alpha: 0.12, distribution: ggx}
plain:
  type: sphere
  center: [-1.25, 0, 0]
  radius: 0.5
  bsdf: {type: roughconductor, material: Cu, alpha: 0.08, distribution: ggx}
normal-mapped:
  type: sphere
  center: [0, 0, 0]
  radius: 0.5
  bsdf:
    type: normalmap
    normalmap: {type: bitmap, filename: textures/hammered-normals.png, raw: true, to_uv: {scale: [4, 2, 1]}}
    bsdf: {type: roughconductor, material: Cu, alpha: 0.08, distribution: ggx}
bump-mapped:
  type: sphere
  center: [1.25, 0, 0]
  radius: 0.5
  bsdf:
    type: bumpmap
    scale: 0.03
    heights: {type: bitmap, filename: textures/hammered-heights.png, raw: true, to_uv: {scale: [4, 2, 1]}}
    bsdf: {type: roughconductor, material: Cu, alpha: 0.08, distribution: ggx}
