# A 1024-count encoder (6.1 mrad steps) instead of an exact position: tracking is unaffected, the
# payload estimate ends biased low (about 1.46 kg).
base: paper.yaml
name: quantization
sensor: {counts_per_rev: 1024}
