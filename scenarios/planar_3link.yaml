# The paper's controller (section 6 gains and initial estimates) on the three-link planar arm
# of mjcf/planar_3link: one link more than eq. (38), the controller's model from MuJoCo (the
# plant's MJCF as written), the 1.5 kg payload at the last tip unknown, a square command.
name: planar_3link
duration: 20.0            # s
control_period: 0.01      # s (Delta)
physics_substeps: auto    # MuJoCo RK4 steps per control period: at least 2 (5 ms)
seed: 0
plant:
  model: ../mjcf/planar_3link/planar_3link.xml
  payload_mass: 1.5       # kg, the true payload = theta
  # q0: the model's home keyframe (0, 0, 0)
controller:
  type: observer_backstepping
  # model: the plant's MJCF (default without known); payload_body: payload (default)
  K: 5                    # 1/s, every joint
  Gamma: 0.1
  C1: 2                   # 1/s
  C2: 2                   # 1/s
  d: 1
  qdot_hat0: 1            # rad/s
  theta_hat0: 0.7         # kg
reference:
  type: square
  amplitude: [1.0, 1.0, 1.0]   # rad
  period: 10.0            # s
  filter_pole: 2.0        # 1/s (a of eq. 44)
