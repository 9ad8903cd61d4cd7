# A colour ramp on the diffuse walls seen through a glossy gold torus and an aluminium panel:
# the styled walls stay consistent in the rough reflections (the point of the SRE).
description: Colour ramp seen through glossy reflection.
scene: glossy.yaml
styles:
  ramp:
    type: ramp
    scale: 0.8
    smooth: true
    stops:
      - [0.0, [0.05, 0.02, 0.15]]
      - [0.4, [0.55, 0.15, 0.35]]
      - [1.0, [1.0, 0.85, 0.45]]
bindings:
  - {bsdf: white, style: ramp}
exact:
  inner_samples: [8, 4, 1]
render: {spp: 8, width: 128, height: 96}
