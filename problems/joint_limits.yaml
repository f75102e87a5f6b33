# A tilt of 0.35 rad about x and 0.25 rad about y on the jointed robot (hexapod platform joints
# limited to 25 deg, tripod joints to 35 deg). With the constant Delta = 0.5 of the nominal path
# the hexapod takes half of the tilt and its platform joint 1 reaches 30.3 deg (from about
# u = 0.67 on); the planners repair it by giving the tripod the larger share (at the goal the
# scalar Deltas proven singularity-free are [0, 0.3946]).
name: joint-limits
robot: robots/jointed.yaml
start: [0, 0, 20, 0, 0, 0]
goal: [0, 20, 40, 0.35, 0.25, 0]
samples: 101
delta: 0.5
delta_bounds: [0, 1]
margins: {det_hex_ratio: 0.1, det_tri_ratio: 0.1, stroke: 0, clearance: 2}   # mm: stroke, clearance
detour: {max_offset: 20}                                                      # mm
timing: {rate_hz: 100}
objective: smooth
