# The payload changes mid-run, unannounced: 1.5 -> 3 kg at 6 s, 3 -> 0.75 kg at 18 s. theta_hat
# follows each step (README: how fast).
base: paper.yaml
name: payload_step
duration: 30.0                        # s
events:
  - {time: 6.0, payload_mass: 3.0}    # s, kg
  - {time: 18.0, payload_mass: 0.75}
