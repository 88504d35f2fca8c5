# The paper scenario with the measurement two control periods (20 ms) late: still stable, but
# theta_hat settles much later. `robobs sweep scenarios/paper.yaml --find-boundary
# sensor.delay_steps` finds where delay breaks the loop (README).
base: paper.yaml
name: paper_delay
sensor: {delay_steps: 2}              # control periods
