# The three-link arm's payload changes mid-run, unannounced: 1.5 -> 2.5 kg at 20 s, after
# theta_hat has converged to 1.5 kg. theta_hat follows (within 2 % of 2.5 kg from 23 s on).
base: planar_3link.yaml
name: planar_3link_payload_step
duration: 40.0                        # s
events:
  - {time: 20.0, payload_mass: 2.5}   # s, kg
