# The default robot with rated actuator forces and the masses of its platforms (assumed
# figures for a bench-top machine): the robot of the payload problems.
name: loaded
hexapod:
  base_joints:     {radius: 150, angles_deg: [-10, 10, 110, 130, 230, 250]}
  platform_joints: {radius: 130, angles_deg: [-40, 40, 80, 160, 200, 280]}
  home_height: 224
tripod:
  lower_joints: {radius: 80, angles_deg: [90, 210, 330]}
  upper_joints: {radius: 60, angles_deg: [90, 210, 330]}
  home_height: 231
tool_offset: [0, 0, 0]
legs: {min: 226.11, max: 326.11}
actuators: {v_max: 30, a_max: 100, f_max: 155}   # mm/s, mm/s^2, N (small actuators)
bodies:                                          # kg, mm (in the body's frame), kg mm^2
  platform_a: {mass: 4.0, com: [0, 0, 15], inertia: [9000, 9000, 16000]}
  platform_e: {mass: 1.5, com: [0, 0, 5], inertia: [1500, 1500, 2700]}
