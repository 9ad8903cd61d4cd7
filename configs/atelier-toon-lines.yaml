# A run config over a CC0 Mitsuba 3 XML scene of some size (configs/atelier: 61k triangles in two
# PLY meshes, bitmap and checkerboard textures, an environment map and a sun): toon shading on the
# wall, the vase and the box, black depth outlines seen directly, in the gold knot and through
# the glass ball (depth 1), and albedo-edge lines where a texture's albedo jumps (the floor's
# grout, the marble's veins, the box's checks; the wood grain's soft rings stay below the
# threshold).
description: The CC0 atelier scene (XML, 61k triangles, textures, envmap) with toon shading, outlines and albedo-edge lines.
scene: atelier/atelier.xml
styles:
  toon: {type: toon, width: 0.125}
bindings:
  - {shape: wall, style: toon, then: disable}
  - {shape: vase, style: toon, then: disable}
  - {shape: box, style: toon, then: disable}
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
      threshold: 0.12
      stencil: {type: disk, radius: 1.2}
      comparisons: 16
      depths: [0]
      appearance: {type: constant, colour: [0.1, 0.05, 0.03]}
exact:
  inner_samples: [8]
render: {spp: 16, width: 320, height: 240}
