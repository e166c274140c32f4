# Many targets (docs/many_targets.md): the team controller (osa over every track) against the baseline that
# gives each UAV its nearest track and against no control, four UAVs, 2 to 4 targets, missed echoes and
# sparse clutter, tracks from their priors.
#   uavtrack study run studies/many_targets.yaml --out runs/many_targets && uavtrack study report runs/many_targets
controllers: [none, nearest, osa]
seeds: 20
steps: 600
parameters:
  uavs: 4
  detection_probability: 0.9
  clutter_rate: 2.0
grid:
  targets: [2, 3, 4]
