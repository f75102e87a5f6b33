# Proven infeasible by the joints: the hexapod alone carries the yaw (Delta splits only z, alpha
# and beta), so at the goal's yaw of 0.8 rad its platform joints tilt 28.4 deg, over their 25
# deg limit on the jointed robot, for every Delta in [0, 1]. Legs, both ratios and the
# clearances stay within their limits.
name: joint-infeasible
robot: robots/jointed.yaml
start: [0, 0, 30, 0, 0, 0]
goal: [0, 0, 30, 0, 0, 0.8]
samples: 101
delta: 0.5
delta_bounds: [0, 1]
margins: {det_hex_ratio: 0.1, det_tri_ratio: 0.1, stroke: 0, clearance: 2}   # mm: stroke, clearance
detour: {max_offset: 20}                                                      # mm
timing: {rate_hz: 100}
