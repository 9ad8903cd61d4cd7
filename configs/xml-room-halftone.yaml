# A run config over a Mitsuba 3 XML scene: configs/xml/room.xml (a copper ball and a plastic box
# in a small room), with image-space halftone dots on the box and the ball's reflection of it.
# `scene.*` --set keys reach into the XML's dict as into a YAML scene's, and -D sets the XML's
# own parameters: nlnrc-style render configs/xml-room-halftone.yaml -D wall=0.3 (darker walls).
description: Halftone on a Mitsuba XML scene (the box and its reflection in the copper ball).
scene: xml/room.xml
styles:
  dots:
    type: image_halftone
    scale: 0.7
    period: 5
    reference_width: 160
    angle_deg: 30
    ink: [0.08, 0.04, 0.02]
bindings:
  - {shape: box, style: dots}
exact:
  inner_samples: [8, 1]
render: {spp: 32, width: 160, height: 160}
