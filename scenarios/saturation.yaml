# The motors deliver at most 50 Nm: the 314 Nm start is clipped, the observer (which uses the
# commanded torque) is misled, tracking degrades for seconds, theta_hat still converges.
base: paper.yaml
name: saturation
plant: {torque_limit: [50.0, 50.0]}   # Nm
