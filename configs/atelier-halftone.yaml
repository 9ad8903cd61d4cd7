# Image-space halftone on the CC0 atelier scene (configs/atelier, Mitsuba 3 XML): dots on the
# marble vase and the checkered box, lifted into path space, so they stay on the objects in the
# gold knot's reflection and through the glass ball.
description: The CC0 atelier scene with image-space halftone dots on the vase and the box, seen directly, reflected and refracted.
scene: atelier/atelier.xml
styles:
  dots:
    type: image_halftone
    scale: 0.7
    period: 5
    reference_width: 320
    angle_deg: 30
    ink: [0.08, 0.04, 0.02]
bindings:
  - {shape: vase, style: dots}
  - {shape: box, style: dots}
exact:
  inner_samples: [8, 1]
render: {spp: 16, width: 320, height: 240}
