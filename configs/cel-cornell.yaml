# Cel-shaded Cornell box (SRE supplemental S5.2 cel form), exact SRE path tree.
description: Cornell box with SRE cel shading on every wall, direct application with 16/4/1 inner samples.
scene: cornell-box
styles:
  cel: {type: cel, thresholds: [0.15, 0.5], levels: [0.05, 0.3, 0.8]}
bindings:
  - {bsdf: white, style: cel}
  - {bsdf: red, style: cel}
  - {bsdf: green, style: cel}
exact:
  estimator: direct
  inner_samples: [16, 4, 1]
render: {spp: 16, width: 128, height: 128}
