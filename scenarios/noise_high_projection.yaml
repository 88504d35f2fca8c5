# noise_high.yaml with the adaptation projected onto known bounds of the payload, 0.5..5 kg:
# theta_hat stays inside them and M_hat(q) positive definite throughout, tracking improves;
# the noise-induced bias remains (theta_hat sits at the lower bound).
base: noise_high.yaml
name: noise_high_projection
controller:
  adaptation: {theta_bounds: [0.5, 5.0]}   # kg
