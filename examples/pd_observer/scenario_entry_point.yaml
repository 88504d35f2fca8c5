# The same controller named by its entry point (group robobs.controllers, declared in
# pyproject.toml here): needs `pip install -e examples/pd_observer`.
base: scenario.yaml
name: pd_observer_entry_point
controller:
  type: pd_observer
  Kp: [100.0, 50.0]
  Kd: [20.0, 10.0]
  epsilon: 0.02
  gravity_payload: 0.7
