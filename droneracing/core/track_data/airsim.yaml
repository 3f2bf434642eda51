# AirSim: one of the three benchmark tracks of Song et al., IROS 2021.
# Source: gate figures of envsim/parameters/tracks/AirSim.yaml in the MIT-licensed repository
# uzh-rpg/agile_flight (commit 03dc117), converted to ENU metres, z up; position is the centre
# of the opening, yaw_deg the heading of the traversal direction (0 = +x, 90 = +y).
# z_shift_m = 57.77 was added to every source z. Gate opening 1.6 m (the paper gives none).
# start.position is the source's start (at rest, level); the start heading points at G1.
name: airsim
title: AirSim
closed: true
gate_size: 1.6
thrust_to_weight: 6.4  # the paper's setting for this track
start: {position: [6.37, 81.43, 14.9]}
gates:
  - {name: G1, position: [10.38, 80.77, 14.2], yaw_deg: -19.8}
  - {name: G2, position: [18.11, 76.26, 14.2], yaw_deg: -42.0}
  - {name: G3, position: [25.43, 66.28, 14.2], yaw_deg: -59.2}
  - {name: G4, position: [30.06, 56.54, 14.2], yaw_deg: -71.5}
  - {name: G5, position: [32.3, 45.63, 13.9], yaw_deg: -103.2}
  - {name: G6, position: [26.5, 38.19, 14.4], yaw_deg: -153.2}
  - {name: G7, position: [3.26, 37.56, 14.2], yaw_deg: 170.1}
  - {name: G8, position: [-16.86, 45.41, 11.2], yaw_deg: 122.1}
  - {name: G9, position: [-15.49, 63.18, 5.7], yaw_deg: 72.1}
  - {name: G10, position: [-6.32, 78.21, 2.0], yaw_deg: 39.3}
  - {name: G11, position: [5.14, 82.38, 2.0], yaw_deg: 16.1}
  - {name: G12, position: [14.55, 84.43, 2.59], yaw_deg: -1.3}
  - {name: G13, position: [23.85, 82.83, 25.7], yaw_deg: -13.9}
  - {name: G14, position: [38.25, 78.13, 26.4], yaw_deg: -40.9}
  - {name: G15, position: [51.05, 52.13, 31.9], yaw_deg: -89.3}
  - {name: G16, position: [44.95, 38.93, 31.9], yaw_deg: -130.6}
  - {name: G17, position: [25.95, 26.33, 37.9], yaw_deg: -163.2}
  - {name: G18, position: [11.65, 26.33, 45.0], yaw_deg: -175.2}
  - {name: G19, position: [-10.14, 22.63, 51.4], yaw_deg: -153.7}
  - {name: G20, position: [-24.64, 9.13, 59.88], yaw_deg: -137.0}
  - {name: G21, position: [-28.0, 6.0, 61.86], yaw_deg: -137.0}
