# Feature lines on textures: the albedo metric draws the edges where the textures' albedo changes
# (the floor's grout, the marble's veins), beside black depth outlines, on the textured still
# life of textures-still-life.yaml (bitmap and checkerboard textures, a textured roughness and
# an alpha cut-out); both line types are also seen in the copper ball (depth 1).
description: Albedo-edge lines and outlines on bitmap and checkerboard textures (floor tiles, marble, textured roughness, an alpha cut-out).
scene: textures-still-life.yaml
lines:
  n_aux: 16
  reference_width: 320
  types:
    - name: outline
      metric: depth
      stencil: {type: disk, radius: 1.5}
      comparisons: 16
      depths: [0, 1]
      appearance: {type: constant, colour: [0.0, 0.0, 0.0]}
    - name: albedo-edge
      metric: albedo
      threshold: 0.05
      stencil: {type: disk, radius: 1.2}
      comparisons: 16
      depths: [0, 1]
      appearance: {type: constant, colour: [0.12, 0.06, 0.03]}
render: {spp: 16, width: 320, height: 240}
