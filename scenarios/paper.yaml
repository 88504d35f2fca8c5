# Section 6 of Calugi, Robertsson, Johansson (IROS 2002): the two-link arm with an unknown
# 1.5 kg payload, the paper's gains and initial conditions, a square command of 1 rad.
name: paper
duration: 20.0            # s
control_period: 0.01      # s (Delta)
physics_substeps: auto    # MuJoCo RK4 steps per control period: at least 2 (5 ms), more
                          # where their estimated error would exceed plant.tolerance (README)
seed: 0
plant:
  model: ../mjcf/two_link_arm/two_link_arm.xml
  payload_mass: 1.5       # kg, the true m2 = theta
  q0: [0.0, 0.0]          # rad
  qdot0: [0.0, 0.0]       # rad/s
sensor:
  noise_std: [0.0, 0.0]   # rad
  delay_steps: 0          # control periods
controller:
  type: observer_backstepping
  known: {m1: 1.0, l1: 1.0, l2: 1.0, g: 9.81}   # kg, m, m, m/s^2
  K: [5, 5]               # 1/s
  Gamma: 0.1
  C1: [2, 2]              # 1/s
  C2: [2, 2]              # 1/s
  d: [1, 1, 1, 1]
  qdot_hat0: [1, 1]       # rad/s
  theta_hat0: 0.7         # kg
reference:
  type: square
  amplitude: [1.0, 1.0]   # rad
  period: 10.0            # s
  filter_pole: 2.0        # 1/s (a of eq. 44)
