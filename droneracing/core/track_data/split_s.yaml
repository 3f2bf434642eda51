# Split-S: one of the three benchmark tracks of Song et al., IROS 2021.
# Source: gate figures of envsim/parameters/tracks/SplitS.yaml in the MIT-licensed repository
# uzh-rpg/agile_flight (commit 03dc117), converted to ENU metres, z up; position is the centre
# of the opening, yaw_deg the heading of the traversal direction (0 = +x, 90 = +y).
# z_shift_m = 0.0 was added to every source z. Gate opening 1.6 m (the paper gives none).
# start.position is the source's start (at rest, level); the start heading points at G1.
name: split_s
title: Split-S
closed: true
gate_size: 1.6
thrust_to_weight: 3.3  # the paper's setting for this track
start: {position: [-5.0, -4.5, 3.6]}
gates:
  - {name: G1, position: [-0.9, -1.27, 3.48], yaw_deg: 0.0}
  - {name: G2, position: [9.09, 6.26, 1.08], yaw_deg: 0.0}
  - {name: G3, position: [9.27, -3.46, 1.17], yaw_deg: -144.0}
  - {name: G4, position: [-4.5, -6.14, 3.4], yaw_deg: -180.0}
  - {name: G5, position: [-4.48, -5.94, 1.05], yaw_deg: 0.0}
  - {name: G6, position: [4.45, -0.8, 1.09], yaw_deg: 88.0}
  - {name: G7, position: [-2.65, 6.51, 1.3], yaw_deg: -163.0}
