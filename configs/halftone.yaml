# Object-space halftone dots on every diffuse surface of the Cornell box.
description: Halftone (NL-NRC HalfToneSurface form) on the Cornell box, first hit only.
scene: cornell-box
styles:
  dots: {type: halftone, spacing: 0.06, radius: 1.3, radius_scale: 0.7, dark_tone: 0.05, light_tone: 1.0}
bindings:
  - {bsdf: white, style: dots, then: disable}
  - {bsdf: red, style: dots, then: disable}
  - {bsdf: green, style: dots, then: disable}
exact:
  inner_samples: [16]
render: {spp: 16, width: 128, height: 128}
