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
# Collision model (energy_planner/geometry.py): capsules fitted to the UR10's links (the
# standard dimensions: shoulder and elbow housings of 0.15 m diameter, upper arm 0.612 m
# and forearm 0.5723 m long (its tube ends at the wrist 1 housing), wrist housings of
# 0.1 m diameter), each a segment [a, b] in
# its link's frame and a radius [m]. Capsules on non-adjacent links are checked against
# each other; the moving ones against the cell's obstacles.
collision:
  capsules:
    - {name: base, link: base_link, a: [0, 0, 0], b: [0, 0, 0.10], radius: 0.09}
    - {name: shoulder, link: shoulder_link, a: [0, 0, 0], b: [0, 0.16, 0], radius: 0.08}
    - {name: upper_arm, link: upper_arm_link, a: [0, 0, 0], b: [0, 0, 0.612], radius: 0.075}
    - {name: elbow, link: forearm_link, a: [0, 0, 0], b: [0, 0.1719, 0], radius: 0.075}
    - {name: forearm, link: forearm_link, a: [0, 0, 0], b: [0, 0, 0.50], radius: 0.055}
    - {name: wrist_1, link: wrist_1_link, a: [0, 0, 0], b: [0, 0.10, 0], radius: 0.05}
    - {name: wrist_2, link: wrist_2_link, a: [0, 0, 0], b: [0, 0, 0.1157], radius: 0.05}
    - {name: wrist_3, link: wrist_3_link, a: [0, 0, 0], b: [0, 0.08, 0], radius: 0.045}
  # Pairs the link geometry decides in every configuration (a sweep of 3000 random
  # configurations): within 1 cm always (wrist 1 and 3 sit 0.12 m apart across the short
  # wrist 2 link; wrist 2 turns in a plane 0.115 m beside the forearm's axis), or never
  # closer than 5 cm (the rest: the offsets of the shoulder and elbow keep them apart).
  exclude_pairs: [[wrist_1, wrist_3], [forearm, wrist_2], [base, upper_arm], [base, elbow],
                  [shoulder, elbow], [elbow, wrist_2], [elbow, wrist_3]]
