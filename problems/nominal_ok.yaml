# A small motion that the nominal septic path with constant Delta = 0.5 already solves.
name: nominal-ok
robot: robots/default.yaml
start: [0, 0, 0, 0, 0, 0]
goal: [30, 20, 40, 0.05, 0.1, 0.1]
