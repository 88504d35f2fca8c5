# The paper's controller on the seven-joint Franka Emika Panda of mjcf/panda (Menagerie's link
# masses, centres of mass, inertias and armature): an unknown 2 kg payload at the flange, the
# controller's model the plant's MJCF as written (its payload mass is theta_hat), a 0.3 rad
# square command about the home pose on every joint, within the Panda's joint torque limits.
name: panda
duration: 20.0            # s
control_period: 0.01      # s (Delta)
physics_substeps: auto    # MuJoCo RK4 steps per control period: at least 2 (5 ms)
seed: 0
plant:
  model: ../mjcf/panda/panda.xml
  payload_mass: 2.0       # kg, the true payload = theta
  # q0: the model's home keyframe (0, 0, 0, -1.57079, 0, 1.57079, -0.7853)
  torque_limit: [87, 87, 87, 87, 12, 12, 12]   # Nm, the Panda's joint torque limits
controller:
  type: observer_backstepping
  # model: the plant's MJCF (default without known); payload_body: payload (default)
  K: 5                    # 1/s, every joint
  Gamma: 1.0               # kg s^2/m^2: within 2 % of the payload from 1.3 s (0.1: 8.9 s)
  C1: 2                   # 1/s
  C2: 2                   # 1/s
  d: 1
  qdot_hat0: 0            # rad/s: the arm starts at rest
  theta_hat0: 0.7         # kg
reference:
  type: square
  amplitude: 0.3          # rad, every joint
  period: 10.0            # s
  filter_pole: 2.0        # 1/s (a of eq. 44)
  offset: [0, 0, 0, -1.57079, 0, 1.57079, -0.7853]   # rad: about the home pose
  start: [0, 0, 0, -1.57079, 0, 1.57079, -0.7853]    # rad: the filter starts at rest there
