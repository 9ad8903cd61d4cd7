# Mitsuba's principledthin as thin sheets under the EXR sky (configs/maps/sky.exr), in front of a
# copper ball: a leaf-green sheet with diffuse transmission (diff_trans 1.2), a frosted thin
# glass (spec_trans 0.9) and a tiled panel that blends two textured BSDFs (a blendbsdf whose
# nested rough plastic and diffuse are both textured).
type: scene
integrator: {type: path, max_depth: 10}
sensor:
  type: perspective
  fov: 42
  to_world: {lookat: {origin: [0, 1.4, 5.2], target: [0, 0.4, 0], up: [0, 1, 0]}}
  sampler: {type: independent, sample_count: 64}
  film: {type: hdrfilm, width: 320, height: 200}
sky:
  type: envmap
  filename: maps/sky.exr
  to_world: {rotate: {axis: [0, 1, 0], angle: 200}}
floor:
  type: rectangle
  to_world: [{translate: [0, -0.5, 0]}, {rotate: {axis: [1, 0, 0], angle: -90}}, {scale: 4}]
  bsdf: {type: diffuse, reflectance: [0.45, 0.42, 0.38]}
ball:
  type: sphere
  center: [0, 0.1, -1.2]
  radius: 0.6
  bsdf: {type: roughconductor, material: Cu, alpha: 0.15, distribution: ggx}
leaf:
  type: rectangle
  to_world: [{translate: [-1.3, 0.35, 0.2]}, {rotate: {axis: [0, 1, 0], angle: 25}}, {scale: [0.5, 0.85, 1]}]
  bsdf: {type: principledthin, base_color: [0.3, 0.65, 0.12], roughness: 0.6, diff_trans: 1.2, sheen: 0.3}
frosted:
  type: rectangle
  to_world: [{translate: [0.05, 0.35, 0.5]}, {scale: [0.5, 0.85, 1]}]
  bsdf: {type: principledthin, base_color: [0.92, 0.96, 1.0], roughness: 0.25, spec_trans: 0.9, eta: 1.5}
tiles:
  type: rectangle
  to_world: [{translate: [1.35, 0.35, 0.2]}, {rotate: {axis: [0, 1, 0], angle: -25}}, {scale: [0.5, 0.85, 1]}]
  bsdf:
    type: twosided
    bsdf:
      type: blendbsdf
      weight: {type: bitmap, filename: textures/marble.png}
      glaze: {type: roughplastic, alpha: 0.08, distribution: ggx,
              diffuse_reflectance: {type: bitmap, filename: textures/tiles.png, to_uv: {scale: [1, 2, 1]}}}
      clay: {type: diffuse, reflectance: {type: checkerboard, color0: [0.15, 0.2, 0.45], color1: [0.8, 0.75, 0.6],
                                          to_uv: {scale: [3, 6, 1]}}}
