# The default robot with joint tilt limits and legs of a finite diameter (assumed figures for
# a bench-top machine): the robot of the joint problems.
name: jointed
hexapod:
  base_joints:     {radius: 150, angles_deg: [-10, 10, 110, 130, 230, 250]}
  platform_joints: {radius: 130, angles_deg: [-40, 40, 80, 160, 200, 280]}
  home_height: 224
tripod:
  lower_joints: {radius: 80, angles_deg: [90, 210, 330]}
  upper_joints: {radius: 60, angles_deg: [90, 210, 330]}
  home_height: 231
tool_offset: [0, 0, 0]
# legs: mm; diameter the widest part of a small actuator (motor and tube), leaving 22 mm
# between the closest legs at home (base joints of pairs 1-2, 3-4, 5-6 are 52.09 mm apart)
legs: {min: 226.11, max: 326.11, diameter: 30}
actuators: {v_max: 30, a_max: 100}   # mm/s, mm/s^2
joints:                              # deg, each joint's tilt from its home direction
  hexapod_base: 30                   # universal joints on the base
  hexapod_platform: 25               # compact spherical rod ends under platform A
  tripod_lower: 35                   # universal joints on A
  tripod_upper: 35                   # universal joints under E
