# The start is outside the stroke limits for every admissible Delta: 40 mm below home, the
# hexapod legs (lowered by about Delta * 40 mm) and the tripod legs (by (1 - Delta) * 40 mm)
# cannot both stay above 226.11 mm.
name: start-out-of-stroke
robot: robots/default.yaml
start: [0, 0, -40, 0, 0, 0]
goal: [30, 20, 40, 0.05, 0.1, 0.1]
