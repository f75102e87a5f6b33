# The goal is singularity-free only for Delta in about [0.025, 0.04], while the end of the
# path needs Delta near 1 (with a detour). A scalar Delta cannot get from one to the other:
# the greedy planner fails at the goal and so does the optimal planner with a scalar Delta
# (IPOPT: locally infeasible). A per-freedom Delta (z, alpha, beta each its own function)
# solves it, so this problem asks for one.
name: narrow-goal
robot: robots/default.yaml
start: [-7.8, 56.9, 31.8, 0.17, -0.05, 0]
goal: [21.2, -52.7, 4.45, -0.11, 0.19, -0.26]
optimal: {delta_per_freedom: true}
