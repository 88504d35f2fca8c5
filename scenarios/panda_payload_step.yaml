# The Panda's payload changes mid-run, unannounced: 2 -> 3 kg at 10 s, after theta_hat has
# converged to 2 kg. theta_hat follows within the Panda's torque limits.
base: panda.yaml
name: panda_payload_step
duration: 20.0                        # s
events:
  - {time: 10.0, payload_mass: 3.0}   # s, kg
