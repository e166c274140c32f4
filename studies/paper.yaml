# The paper's comparison (Zhan, Casbeer & Swindlehurst, 2005): no control against the one-step-ahead (OSA)
# and maximum-expected-information (MEM) gradient controllers, two UAVs on the built-in paper scenario.
#   uavtrack study run studies/paper.yaml --out runs/paper && uavtrack study report runs/paper
# Format: docs/study.md. Add a grid to sweep, e.g.  grid: {uavs: [2, 4, 8], delay_variance: [50.0, 100.0]}
controllers: [none, osa, mem]
seeds: 100
steps: 900
