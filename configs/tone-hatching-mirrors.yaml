# Image-space hatching that follows objects into curved mirrors (LLaT S2, the setting of S2 Fig. 2).
# A torus and a ball stand on a spherical mirror's side; two more curved mirrors behind them
# reflect the group again. The hatching is drawn in image space (periods in pixels): on directly
# seen surfaces it is the camera projection; in the mirrors the vertex is lifted back to an image
# coordinate through the anchor cache (camera-specular paths in closed form, the rest by linear MLS).
description: Image-space cross-hatching on a torus and a ball, seen directly and in three curved mirrors.
scene:
  type: scene
  integrator: {type: path, max_depth: 6}
  sensor:
    type: perspective
    fov: 42
    to_world: {lookat: {origin: [0.0, 1.3, 5.2], target: [0.0, 0.15, -0.3], up: [0, 1, 0]}}
    film: {type: hdrfilm, width: 320, height: 240}
  floor:
    type: rectangle
    to_world: [{translate: [0, -0.5, 0]}, {rotate: {axis: [1, 0, 0], angle: -90}}, {scale: 6}]
    bsdf: {type: diffuse, reflectance: [0.8, 0.78, 0.72]}
  mirror-ball:
    type: sphere
    center: [0.0, 0.1, -0.2]
    radius: 0.6
    bsdf: {type: conductor}
  mirror-left:
    type: sphere
    center: [-2.3, 0.7, -2.4]
    radius: 1.2
    bsdf: {type: conductor}
  mirror-right:
    type: sphere
    center: [2.3, 0.7, -2.4]
    radius: 1.2
    bsdf: {type: conductor}
  torus:
    type: obj
    filename: meshes/torus.obj
    to_world: [{translate: [-0.75, -0.1, 0.55]}, {rotate: {axis: [1, 0, 0], angle: 60}}, {scale: 0.38}]
    bsdf: {type: diffuse, reflectance: [0.85, 0.5, 0.3]}
  ball:
    type: sphere
    center: [0.8, -0.1, 0.5]
    radius: 0.4
    bsdf: {type: diffuse, reflectance: [0.35, 0.55, 0.85]}
  sun:
    type: point
    position: [3.0, 5.0, 4.0]
    intensity: [45, 43, 40]
  sky:
    type: constant
    radiance: [0.3, 0.32, 0.36]
styles:
  hatch:
    type: image_hatching
    scale: 0.35
    layers:
      - {angle_deg: 45, period: 6, threshold: 0.25, width: 0.35}
      - {angle_deg: -45, period: 6, threshold: 0.55, width: 0.35}
      - {angle_deg: 0, period: 5, threshold: 0.8, width: 0.4}
bindings:
  - {shape: torus, style: hatch}
  - {shape: ball, style: hatch}
tone:
  anchors_per_pixel: 1
  max_depth: 4
exact:
  inner_samples: [8, 1]
render: {spp: 16}
