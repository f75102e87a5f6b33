# Proven infeasible by the sign argument: the yaw turns from 0 to 2 rad across Fichter's
# singularity (gamma = pi/2, zero tilt, every height), so det_hex_ratio is negative at the goal
# for every admissible Delta and positive at the start. The long-stroke robot keeps the legs
# within their strokes, so the singularity alone decides.
name: yaw-infeasible
robot: robots/long_stroke.yaml
start: [0, 0, 0, 0, 0, 0]
goal: [0, 0, 20, 0, 0, 2.0]
