# A square pass over the workspace: start above home, two pass-through corners, a dwell at
# the third corner (e.g. a measurement), back to the start.
name: task-square
robot: robots/default.yaml
waypoints:
  - [0, 0, 20, 0, 0, 0]
  - {pose: [40, 0, 25, 0.05, 0, 0], stop: false}
  - {pose: [40, 40, 30, 0.05, 0.05, 0], stop: false}
  - {pose: [0, 40, 25, 0, 0.05, 0], dwell: 0.5}
  - [0, 0, 20, 0, 0, 0]
samples: 101
