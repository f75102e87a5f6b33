# A 20 kg payload carried off-centre by the loaded robot (actuators rated 155 N, 10 % kept in
# reserve: 139.5 N). With the constant Delta = 0.5 of the nominal path a leg's static force
# reaches about 154 N; the planners keep every force within 139.5 N by giving the tripod a
# larger share, and the proof covers every u.
name: payload
robot: robots/loaded.yaml
start: [23.694, 22.495, 35.824, 0.083, -0.203, -0.131]
goal: [33.513, -21.623, 30.246, -0.215, -0.018, -0.127]
samples: 101
delta: 0.5
delta_bounds: [0, 1]
margins: {det_hex_ratio: 0.1, det_tri_ratio: 0.1, stroke: 0, force: 0.1}   # force: of f_max
detour: {max_offset: 20}                                                    # mm
timing: {rate_hz: 100}
payload: {mass: 20, com: [30, 0, 80], inertia: [2.0e5, 2.0e5, 1.0e5]}       # kg, mm, kg mm^2
gravity: [0, 0, -9810]                                                      # mm/s^2
objective: smooth
