# Object-space cross-hatching on the boxes of the Cornell box, walls left photoreal.
description: Cross-hatched boxes (SRE Fig. 12 style) in the Cornell box.
scene: cornell-box
styles:
  hatch:
    type: hatching
    scale: 0.6
    paper: [0.9, 0.88, 0.8]
    layers:
      - {direction: [1, 1, 0], period: 0.04, threshold: 0.2, width: 0.35}
      - {direction: [1, -1, 0.3], period: 0.04, threshold: 0.5, width: 0.35}
      - {direction: [0, 1, 1], period: 0.03, threshold: 0.8, width: 0.4}
bindings:
  - {shape: small-box, style: hatch}
  - {shape: large-box, style: hatch}
exact:
  inner_samples: [16, 2, 1]
render: {spp: 16, width: 128, height: 128}
