# A poor position sensor, 10 mrad of white noise per joint, for 60 s: the gradient law (65) has
# no protection against noise; theta_hat wanders (below zero and up to 3.7 kg) and M_hat(q) goes
# indefinite again and again. Compare noise_high_projection.yaml.
base: paper.yaml
name: noise_high
duration: 60.0                        # s
sensor: {noise_std: [0.01, 0.01]}     # rad
