# A longer-stroke variant of the default robot (same geometry, legs 150..450 mm), so that
# large yaw motions stay within the strokes and only the singularities limit them.
name: long-stroke
hexapod:
  base_joints:     {radius: 150, angles_deg: [-10, 10, 110, 130, 230, 250]}
  platform_joints: {radius: 130, angles_deg: [-40, 40, 80, 160, 200, 280]}
  home_height: 224
tripod:
  lower_joints: {radius: 80, angles_deg: [90, 210, 330]}
  upper_joints: {radius: 60, angles_deg: [90, 210, 330]}
  home_height: 231
tool_offset: [0, 0, 0]
legs: {min: 150, max: 450}
actuators: {v_max: 30, a_max: 100}      # mm/s, mm/s^2
