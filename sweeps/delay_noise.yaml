# 200 short runs of the paper scenario over delay, noise and seed: where does it stop working?
base: ../scenarios/paper.yaml
set: {duration: 10.0}                 # s
mode: grid
axes:
  sensor.delay_steps: [0, 1, 2, 3, 4, 5, 6, 7, 8, 9]    # control periods
  sensor.noise_std: [0.0, 0.001, 0.003, 0.01]           # rad, on every joint
  seed: [0, 1, 2, 3, 4]
