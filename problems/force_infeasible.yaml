# Proven infeasible by force: at the goal (a yaw of 1 rad, far from Fichter's singularity:
# det_hex_ratio about 0.25) the 20 kg payload needs more than 180 N of some leg for every
# Delta in [0, 1], over the loaded robot's 139.5 N (155 N less 10 %).
name: force-infeasible
robot: robots/loaded.yaml
start: [0, 0, 20, 0, 0, 0]
goal: [0, 0, 20, 0, 0, 1.0]
samples: 101
delta: 0.5
delta_bounds: [0, 1]
margins: {det_hex_ratio: 0.1, det_tri_ratio: 0.1, stroke: 0, force: 0.1}
detour: {max_offset: 20}
timing: {rate_hz: 100}
payload: {mass: 20, com: [30, 0, 80], inertia: [2.0e5, 2.0e5, 1.0e5]}
gravity: [0, 0, -9810]
