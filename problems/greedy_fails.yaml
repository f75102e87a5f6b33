# The greedy planner fails here: it reaches u = 0.55 on a detour and cannot get back to the
# path without a segment that breaks the stroke limits (it never revises earlier samples).
name: greedy-fails
robot: robots/default.yaml
start: [-6, 24, 15, -0.17, 0.17, -0.08]
goal: [-45, -10, 10, -0.25, -0.21, 0.28]
