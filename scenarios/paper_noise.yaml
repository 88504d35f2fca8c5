# The paper scenario with 1 mrad of white measurement noise per joint: the pure gradient law (65)
# still converges, but theta_hat ends 2 % low and the velocity estimate gets noisy.
base: paper.yaml
name: paper_noise
sensor: {noise_std: [0.001, 0.001]}   # rad
