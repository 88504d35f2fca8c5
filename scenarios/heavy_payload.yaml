# An unknown 10 kg payload, 14 times the initial guess of 0.7 kg: the estimate gets there, slowly,
# and tracking suffers while it does.
base: paper.yaml
name: heavy_payload
plant: {payload_mass: 10.0}           # kg
