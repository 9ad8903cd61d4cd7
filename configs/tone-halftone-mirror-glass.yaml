# Image-space halftone through a planar mirror and through glass (LLaT S2): a halftoned ball and
# box in front of a planar mirror, and a glass sphere between them and the camera. The dots are
# drawn in image space (period in pixels, radius from darkness). A vertex seen in the mirror or
# behind the glass lies on a camera-specular path, whose lifted coordinate is the path's own
# pixel (closed form), so the dots keep their image-space size and orientation there too; the
# glossy bounces (light paths through the glass onto the floor) are inverted by linear MLS.
description: Halftone dots on a ball and a box, seen directly, in a planar mirror and through a glass sphere.
scene:
  type: scene
  integrator: {type: path, max_depth: 8}
  sensor:
    type: perspective
    fov: 40
    to_world: {lookat: {origin: [1.2, 1.2, 5.0], target: [0.0, 0.1, -0.4], up: [0, 1, 0]}}
    film: {type: hdrfilm, width: 320, height: 240}
  floor:
    type: rectangle
    to_world: [{translate: [0, -0.5, 0]}, {rotate: {axis: [1, 0, 0], angle: -90}}, {scale: 6}]
    bsdf: {type: diffuse, reflectance: [0.75, 0.73, 0.68]}
  mirror:
    type: rectangle
    to_world: [{translate: [0, 0.7, -1.4]}, {scale: [2.2, 1.2, 1]}]
    bsdf: {type: conductor}
  ball:
    type: sphere
    center: [-0.8, 0.0, -0.2]
    radius: 0.5
    bsdf: {type: diffuse, reflectance: [0.85, 0.35, 0.25]}
  box:
    type: cube
    to_world: [{translate: [0.55, -0.15, -0.1]}, {rotate: {axis: [0, 1, 0], angle: 30}}, {scale: 0.35}]
    bsdf: {type: diffuse, reflectance: [0.3, 0.5, 0.85]}
  glass:
    type: sphere
    center: [0.6, 0.05, 1.3]
    radius: 0.45
    bsdf: {type: dielectric, int_ior: 1.5}
  sun:
    type: point
    position: [3.0, 4.5, 3.5]
    intensity: [40, 38, 36]
  sky:
    type: constant
    radiance: [0.3, 0.33, 0.38]
styles:
  dots:
    type: image_halftone
    scale: 0.6
    period: 7
    angle_deg: 45
    ink: [0.05, 0.03, 0.08]
bindings:
  - {shape: ball, style: dots}
  - {shape: box, style: dots}
tone:
  max_depth: 5
exact:
  inner_samples: [4, 1]
render: {spp: 32}
