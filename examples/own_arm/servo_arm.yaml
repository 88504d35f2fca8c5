# The paper's controller on a user's own arm (examples/own_arm/servo_arm.xml, written as MuJoCo
# Menagerie writes its models): the walkthrough of docs/arms.md, "Bring your own arm".
name: servo_arm
duration: 20.0            # s
control_period: 0.01      # s (Delta)
physics_substeps: auto    # MuJoCo RK4 steps per control period, chosen by the error control
seed: 0
plant:
  model: servo_arm.xml
  torque_motors: true     # its position servos become torque motors, jointpos sensors added
  integrator: RK4         # the MJCF says implicitfast; physics_substeps: auto needs RK4
  payload_mass: 1.0       # kg, the true payload = theta
  torque_limit: [80, 40]  # Nm: the servos' force limits, which torque_motors drops
  # q0: the model's home keyframe (0.3, 0.6)
controller:
  type: observer_backstepping
  # model: the plant's MJCF as written (servos and all: they enter neither M nor the bias)
  K: 5                    # 1/s
  Gamma: 1.0              # kg s^2/m^2
  C1: 2                   # 1/s
  C2: 2                   # 1/s
  d: 1
  qdot_hat0: 0            # rad/s: the arm starts at rest
  theta_hat0: 0.3         # kg
reference:
  type: square
  amplitude: 0.4          # rad, both joints
  period: 10.0            # s
  filter_pole: 2.0        # 1/s (a of eq. 44)
  offset: [0.3, 0.6]      # rad: about the home pose
  start: [0.3, 0.6]       # rad: the filter starts at rest there
