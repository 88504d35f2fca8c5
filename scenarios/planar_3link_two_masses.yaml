# Two unknown masses on the three-link planar arm of mjcf/planar_3link: the tip mass of link 2
# (tip2, 1 kg in the MJCF) and the 1.5 kg payload at the last tip, theta = [m_tip2, m_payload].
# The paper's gains and the square command of planar_3link.yaml; every joint moves, so the
# wrist's torque feels the payload alone and the elbow's both masses: the two regressor
# columns stay independent (persistent excitation) and both estimates converge.
base: planar_3link.yaml
name: planar_3link_two_masses
controller:
  unknown_bodies: [tip2, payload]
  theta_hat0: [0.5, 0.7]  # kg, one per unknown body
  Gamma: 0.1              # kg s^2/m^2, both bodies (or one per body)
