# Needs the detour method: around u = 0.45 no admissible Delta makes the nominal pose
# singularity-free (tests/test_suite.py proves it on a fine Delta grid); moving the position
# by a few mm does.
name: detour
robot: robots/default.yaml
start: [8, 42, 13, 0, 0.1, 0.13]
goal: [44, -5, 2, 0.13, 0, 0.07]
samples: 101
delta: 0.5
detour: {max_offset: 20}
