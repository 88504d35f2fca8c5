# The paper's two-link arm and command (scenarios/paper.yaml) under a user controller:
# PD on a high-gain velocity observer (pd_observer.py), named by module:Class.
#   pip install -e examples/pd_observer   (or: export PYTHONPATH=examples/pd_observer)
#   robobs run examples/pd_observer/scenario.yaml
base: ../../scenarios/paper.yaml
name: pd_observer
controller:
  type: "pd_observer:PDHighGainObserver"
  Kp: [100.0, 50.0]          # Nm/rad
  Kd: [20.0, 10.0]           # Nm s/rad
  epsilon: 0.02              # s
  gravity_payload: 0.7       # kg, the nominal payload (the true one is 1.5 kg)
