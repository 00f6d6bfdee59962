# Universal Robots UR10: kinematics and link inertias of the ROS-Industrial
# universal_robot description (ur10.urdf beside this file); limits and motor
# parameters of the reference benchmark.
robot_id: ur10
urdf: ur10.urdf
tool_frame: tool0
gravity: [0.0, 0.0, -9.81]          # in the robot base frame [m/s^2]
joints: [shoulder_pan_joint, shoulder_lift_joint, elbow_joint,
         wrist_1_joint, wrist_2_joint, wrist_3_joint]
limits:
  position_min: [-3.14159, -3.14159, -3.14159, -3.14159, -3.14159, -3.14159]   # rad
  position_max: [ 3.14159,  3.14159,  3.14159,  3.14159,  3.14159,  3.14159]   # rad
  velocity:     [2.16, 2.16, 3.15, 3.2, 3.2, 3.2]          # rad/s, symmetric
  acceleration: [6.0, 6.0, 8.0, 12.0, 12.0, 12.0]          # rad/s^2, symmetric
  jerk:         [40.0, 40.0, 50.0, 80.0, 80.0, 80.0]       # rad/s^3, time-optimal baseline only
  torque:       [330.0, 330.0, 150.0, 54.0, 54.0, 54.0]    # N m, symmetric
motors:
  gear_ratio:        [101, 101, 101, 101, 101, 101]                       # G
  torque_constant:   [0.125, 0.125, 0.10, 0.07, 0.07, 0.07]               # km [N m / A]
  back_emf_constant: [0.125, 0.125, 0.10, 0.07, 0.07, 0.07]               # kg [V s / rad]
  resistance:        [0.25, 0.25, 0.40, 0.90, 0.90, 0.90]                 # r  [ohm]
  inductance:        [0.0005, 0.0005, 0.0006, 0.0008, 0.0008, 0.0008]     # l  [H]
  rotor_inertia:     [1.3e-4, 1.3e-4, 7.0e-5, 2.5e-5, 2.5e-5, 2.5e-5]     # Jm [kg m^2]
