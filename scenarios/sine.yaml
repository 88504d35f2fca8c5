# The paper's controller tracking a smooth sine (1 rad, 5 s period) instead of the square command.
base: paper.yaml
name: sine
reference: {type: sine, period: 5.0}  # s
