# A textured still life (Mitsuba's bitmap and checkerboard): a tiled terracotta floor (a bitmap
# tiled 3 x 3 by to_uv), a marble plastic ball (the analytic sphere's uv), a copper ball whose
# roughness is a checkerboard (polished and brushed cells), and a screen of a mask whose opacity
# is a checkerboard (an alpha cut-out). The textures are ours (scripts/make_textures.py).
# configs/textures.yaml draws feature lines on it.
type: scene
integrator: {type: path, max_depth: 6}
sensor:
  type: perspective
  fov: 38
  to_world: {lookat: {origin: [0.2, 1.6, 5.2], target: [0.0, 0.1, 0.0], up: [0, 1, 0]}}
  film: {type: hdrfilm, width: 320, height: 240}
floor:
  type: rectangle
  to_world: [{translate: [0, -0.5, 0]}, {rotate: {axis: [1, 0, 0], angle: -90}}, {scale: 4}]
  bsdf:
    type: diffuse
    reflectance: {type: bitmap, filename: textures/tiles.png, to_uv: {scale: 3}}
marble-ball:
  type: sphere
  center: [-0.95, 0.0, 0.2]
  radius: 0.5
  bsdf:
    type: plastic
    diffuse_reflectance: {type: bitmap, filename: textures/marble.png}
copper-ball:
  type: sphere
  center: [0.35, 0.0, 0.6]
  radius: 0.5
  bsdf:
    type: roughconductor
    material: Cu
    distribution: ggx
    alpha: {type: checkerboard, color0: 0.02, color1: 0.5, to_uv: {scale: [6, 3, 1]}}
screen:
  type: rectangle
  to_world: [{translate: [0.9, 0.45, -1.0]}, {rotate: {axis: [0, 1, 0], angle: -25}}, {scale: [0.9, 0.95, 1]}]
  bsdf:
    type: mask
    opacity: {type: checkerboard, color0: 0.0, color1: 1.0, to_uv: {scale: 5}}
    bsdf: {type: twosided, bsdf: {type: diffuse, reflectance: [0.2, 0.35, 0.7]}}
sun:
  type: point
  position: [2.0, 4.0, 3.0]
  intensity: [28, 27, 25]
sky:
  type: constant
  radiance: [0.35, 0.38, 0.45]
