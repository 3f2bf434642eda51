# AlphaPilot: one of the three benchmark tracks of Song et al., IROS 2021.
# Source: gate figures of envsim/parameters/tracks/AlphaPilot.yaml in the MIT-licensed repository
# uzh-rpg/agile_flight (commit 03dc117), converted to ENU metres, z up; position is the centre
# of the opening, yaw_deg the heading of the traversal direction (0 = +x, 90 = +y).
# z_shift_m = 0.0 was added to every source z. Gate opening 1.6 m (the paper gives none).
# start.position is the source's start (at rest, level); the start heading points at G1.
name: alphapilot
title: AlphaPilot
closed: true
gate_size: 1.6
thrust_to_weight: 6.4  # the paper's setting for this track
start: {position: [18.0, -23.0, 5.3]}
gates:
  - {name: G1, position: [17.2511, 3.6315, 6.3065], yaw_deg: 90.0}
  - {name: G2, position: [16.7498, 39.57, 6.7625], yaw_deg: 135.0}
  - {name: G3, position: [2.3298, 27.868, 2.5465], yaw_deg: -90.0}
  - {name: G4, position: [2.1998, 9.0017, 1.9937], yaw_deg: -90.0}
  - {name: G5, position: [-7.3087, -12.1368, 3.2299], yaw_deg: -90.0}
  - {name: G6, position: [-7.6102, -28.472, 2.6425], yaw_deg: -45.0}
  - {name: G7, position: [-0.009, -33.913, 2.1031], yaw_deg: -0.0}
  - {name: G8, position: [5.8678, -28.44, 2.5675], yaw_deg: 45.0}
  - {name: G9, position: [7.2498, -11.792, 2.5465], yaw_deg: 90.0}
  - {name: G10, position: [-10.2287, 7.7732, 2.0199], yaw_deg: 90.0}
  - {name: G11, position: [-10.0487, 30.6232, 2.8979], yaw_deg: 90.0}
