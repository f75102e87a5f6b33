# The paper's example (MODEL.md): a constant Delta = 0.5 breaks the stroke limits from about
# u = 0.69 on; the planners must repair it.
name: paper-example
robot: robots/default.yaml
start: [10, 10, 10, 0, 0, 0]
goal: [100, 80, 110, 0.15, 0.25, 0]
samples: 101
delta: 0.5
delta_bounds: [0, 1]
margins: {det_hex_ratio: 0.1, det_tri_ratio: 0.1, stroke: 0}   # stroke in mm
detour: {max_offset: 20}                                        # mm, the paper's vartheta
timing: {rate_hz: 100}
objective: smooth
