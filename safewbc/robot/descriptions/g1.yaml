# Unitree G1, 29 actuated joints, from the example-robot-data package.
name: g1
urdf:
  package: example-robot-data
  path: robots/g1_description/urdf/g1_29dof_rev_1_0.urdf
base_link: pelvis
actuated_joints:
  - left_hip_pitch_joint
  - left_hip_roll_joint
  - left_hip_yaw_joint
  - left_knee_joint
  - left_ankle_pitch_joint
  - left_ankle_roll_joint
  - right_hip_pitch_joint
  - right_hip_roll_joint
  - right_hip_yaw_joint
  - right_knee_joint
  - right_ankle_pitch_joint
  - right_ankle_roll_joint
  - waist_yaw_joint
  - waist_roll_joint
  - waist_pitch_joint
  - left_shoulder_pitch_joint
  - left_shoulder_roll_joint
  - left_shoulder_yaw_joint
  - left_elbow_joint
  - left_wrist_roll_joint
  - left_wrist_pitch_joint
  - left_wrist_yaw_joint
  - right_shoulder_pitch_joint
  - right_shoulder_roll_joint
  - right_shoulder_yaw_joint
  - right_elbow_joint
  - right_wrist_roll_joint
  - right_wrist_pitch_joint
  - right_wrist_yaw_joint
# Unitree's motor slots in rt/lowcmd and rt/lowstate (unitree_hg LowCmd_ / LowState_: 35 slots,
# the body uses 29; Unitree's G1 JointIndex order), stated per joint rather than implied by the
# order above.
imu_link: imu_in_pelvis  # LowState_.imu_state is the pelvis IMU
motors:
  protocol: unitree_hg
  slots: 35
  index:
    left_hip_pitch_joint: 0
    left_hip_roll_joint: 1
    left_hip_yaw_joint: 2
    left_knee_joint: 3
    left_ankle_pitch_joint: 4
    left_ankle_roll_joint: 5
    right_hip_pitch_joint: 6
    right_hip_roll_joint: 7
    right_hip_yaw_joint: 8
    right_knee_joint: 9
    right_ankle_pitch_joint: 10
    right_ankle_roll_joint: 11
    waist_yaw_joint: 12
    waist_roll_joint: 13
    waist_pitch_joint: 14
    left_shoulder_pitch_joint: 15
    left_shoulder_roll_joint: 16
    left_shoulder_yaw_joint: 17
    left_elbow_joint: 18
    left_wrist_roll_joint: 19
    left_wrist_pitch_joint: 20
    left_wrist_yaw_joint: 21
    right_shoulder_pitch_joint: 22
    right_shoulder_roll_joint: 23
    right_shoulder_yaw_joint: 24
    right_elbow_joint: 25
    right_wrist_roll_joint: 26
    right_wrist_pitch_joint: 27
    right_wrist_yaw_joint: 28
# Sole frames sit under the ankle-roll links at the height of the four collision spheres'
# bottoms (z = -0.03 - 0.005); the rectangle spans the spheres (x -0.05..0.12, |y| <= 0.025).
# The controller keeps the CoP 5 mm inside it (cop_margin): a CoP on the spheres' line is the
# tipping point, where a small model error rolls the foot onto that edge (robustness-history.md).
contacts:
  - name: left_sole
    parent_link: left_ankle_roll_link
    offset: [0.035, 0.0, -0.035]
    sole: {x_min: -0.085, x_max: 0.085, y_min: -0.025, y_max: 0.025}
    cop_margin: 0.005
  - name: right_sole
    parent_link: right_ankle_roll_link
    offset: [0.035, 0.0, -0.035]
    sole: {x_min: -0.085, x_max: 0.085, y_min: -0.025, y_max: 0.025}
    cop_margin: 0.005
torso_frame: torso_link
hand_frames:
  left: left_rubber_hand
  right: right_rubber_hand
arm_joints:
  - left_shoulder_pitch_joint
  - left_shoulder_roll_joint
  - left_shoulder_yaw_joint
  - left_elbow_joint
  - left_wrist_roll_joint
  - left_wrist_pitch_joint
  - left_wrist_yaw_joint
  - right_shoulder_pitch_joint
  - right_shoulder_roll_joint
  - right_shoulder_yaw_joint
  - right_elbow_joint
  - right_wrist_roll_joint
  - right_wrist_pitch_joint
  - right_wrist_yaw_joint
# Waist yaw and roll held at zero: with only the (tiny-weight) posture task on them, the pelvis
# swung ±0.2 rad in roll and yaw under the upright torso in every step, a centroidal angular
# momentum of ±1.5 N m s that the ALIP model does not have. Waist pitch stays free (bowing).
waist_joints: [waist_yaw_joint, waist_roll_joint]
nominal_posture:
  left_hip_pitch_joint: -0.1
  left_knee_joint: 0.3
  left_ankle_pitch_joint: -0.2
  right_hip_pitch_joint: -0.1
  right_knee_joint: 0.3
  right_ankle_pitch_joint: -0.2
  left_shoulder_pitch_joint: 0.2
  left_shoulder_roll_joint: 0.2
  left_elbow_joint: 0.6
  right_shoulder_pitch_joint: 0.2
  right_shoulder_roll_joint: -0.2
  right_elbow_joint: 0.6
friction:
  mu: 0.7
  gamma: 0.02
  fz_min: 5.0
# PD output dynamics (eq. 15) and cost weights (eq. 16). The posture task only regularizes the
# redundancy left by the other tasks; a larger weight fights the CoM task while squatting.
# The torso's integral gain (s^3 + kd s^2 + kp s + ki stable: ki < kp kd) removes the steady tilt
# a robot heavier or lighter than its model leaves (benchmarks/perturbed_robot.py); the CoM has
# none: its integral winds up while a CoM-floor barrier holds the CoM above its reference.
gains:
  com: {kp: 100.0, kd: 20.0, weight: 10.0}
  torso: {kp: 100.0, kd: 20.0, weight: 5.0, ki: 800.0, integral_limit: 0.01}
  arms: {kp: 100.0, kd: 20.0, weight: 1.0}
  swing_foot: {kp: 400.0, kd: 40.0, weight: 10.0}
  posture: {kp: 25.0, kd: 10.0, weight: 0.001}
  # Joint loops around the QP's accelerations on the swing legs (control/joint_feedback.py): the
  # torque a swing ankle's task asks for is tenths of a N m, the size of a drive's dry friction;
  # kp 25 N m/rad gives 0.2 N m when a joint is 8 mrad behind its integrated target. kd is bounded
  # by the lightest joint: kd dt / M_jj = 0.5 at the ankle roll of the URDF (M_jj 4e-4 kg m^2).
  # With a command delay each joint's loop is slowed to what the latency leaves it (latency_scale).
  swing_joints: {kp: 25.0, kd: 0.1, torque_limit: 1.0}
damping_gain: 2.0
# The gateway's controlled stop (docs/gateway-contract.md): joint PD holding the posture at the
# fault, then a minimum-jerk move to a crouch (hip -Δ, knee ≈ 2Δ, ankle -Δ keeps the feet flat
# and the hips over the ankles). Gains chosen for this project and checked in MuJoCo by the fault
# tests (tests/test_safe_stop.py); wrists are soft because their links are light: kd / M_jj · dt
# is at most 0.82 (wrist roll, standing posture, 1 ms physics step), below the explicit limit 2.
safe_stop:
  gains:
    - joints: [left_hip_pitch_joint, left_hip_roll_joint, left_hip_yaw_joint,
               right_hip_pitch_joint, right_hip_roll_joint, right_hip_yaw_joint]
      kp: 300.0
      kd: 6.0
    - {joints: [left_knee_joint, right_knee_joint], kp: 300.0, kd: 6.0}
    - joints: [left_ankle_pitch_joint, left_ankle_roll_joint, right_ankle_pitch_joint, right_ankle_roll_joint]
      kp: 300.0
      kd: 6.0
    - {joints: [waist_yaw_joint, waist_roll_joint, waist_pitch_joint], kp: 150.0, kd: 4.0}
    - joints: [left_shoulder_pitch_joint, left_shoulder_roll_joint, left_shoulder_yaw_joint, left_elbow_joint,
               right_shoulder_pitch_joint, right_shoulder_roll_joint, right_shoulder_yaw_joint, right_elbow_joint]
      kp: 40.0
      kd: 1.5
    - joints: [left_wrist_roll_joint, left_wrist_pitch_joint, left_wrist_yaw_joint,
               right_wrist_roll_joint, right_wrist_pitch_joint, right_wrist_yaw_joint]
      kp: 10.0
      kd: 0.3
  crouch_posture:
    left_hip_pitch_joint: -0.4
    left_knee_joint: 0.85
    left_ankle_pitch_joint: -0.45
    right_hip_pitch_joint: -0.4
    right_knee_joint: 0.85
    right_ankle_pitch_joint: -0.45
  hold_s: 0.5
  crouch_s: 2.0
# G1's drives have rotor inertia; its URDF (so the controller's model) has none. The values of
# MuJoCo Menagerie's unitree_g1 model, added only by a perturbed simulator (sim_perturbation:
# unmodeled_armature) as a model error the controller must be robust to: at the ankle roll it is
# 18x the URDF's inertia about the joint (M_jj 4e-4 kg m^2 standing), at the ankle pitch 2.6x.
unmodeled_drive_armature:
  - joints: [left_hip_pitch_joint, left_hip_yaw_joint, right_hip_pitch_joint, right_hip_yaw_joint, waist_yaw_joint]
    armature: 0.0102
  - joints: [left_hip_roll_joint, left_knee_joint, right_hip_roll_joint, right_knee_joint]
    armature: 0.0251
  - joints: [left_ankle_pitch_joint, left_ankle_roll_joint, right_ankle_pitch_joint, right_ankle_roll_joint,
             waist_roll_joint, waist_pitch_joint]
    armature: 0.0072
  - joints: [left_shoulder_pitch_joint, left_shoulder_roll_joint, left_shoulder_yaw_joint, left_elbow_joint,
             left_wrist_roll_joint, right_shoulder_pitch_joint, right_shoulder_roll_joint,
             right_shoulder_yaw_joint, right_elbow_joint, right_wrist_roll_joint]
    armature: 0.0036
  - joints: [left_wrist_pitch_joint, left_wrist_yaw_joint, right_wrist_pitch_joint, right_wrist_yaw_joint]
    armature: 0.0043
# MuJoCo collision geoms between the two legs are enabled (and counted): paper IV-D.
collision_groups:
  - [left_hip_roll_link, left_hip_yaw_link, left_knee_link, left_ankle_pitch_link, left_ankle_roll_link]
  - [right_hip_roll_link, right_hip_yaw_link, right_knee_link, right_ankle_pitch_link, right_ankle_roll_link]
