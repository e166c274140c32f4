# The paper's scenario (Zhan, Casbeer & Swindlehurst 2005, section IV) in ROS 2
# params-file format. Every node reads it with `--ros-args --params-file FILE`;
# the offline simulation reads the same file. Units are SI (m, s, rad), the
# frame is ENU with the base station at the origin, headings are REP-103 yaw
# (counter-clockwise from +x). Keys marked "choice" are not given by the paper.
/**:
  ros__parameters:
    dt: 1.0                   # step length [s]
    steps: 900                # steps per run
    seed: 0                   # one seed spawns every random stream
    controller: osa           # none | osa | mem | osa-global | mem-global | osa-rh | package.module:Class | entry point (group uavtrack.controllers)
    target:                     # the paper's one target; M targets: 4 entries per target, target after target
      initial_state: [1000.0, -1000.0, -15.0, 15.0]   # x, y [m], vx, vy [m/s]
      process_noise_diag: [10.0, 10.0, 3.0, 3.0]      # Q diagonal, shared (or 4 per target); truth uses the filter's own Q (choice)
      appear_step: [0]           # per target: the step it appears at ...
      disappear_step: [-1]       # ... and the step after which it is gone (-1: never)
    filter:
      initial_covariance_diag: [100.0, 100.0, 25.0, 25.0]  # P0; estimate starts at x0 + N(0, P0) (choice)
      gate_probability: 0.9999   # NIS gate per UAV (tau, f) pair: rejected if NIS_i > chi2_2 quantile (18.42); 1 = off (choice)
      nis_window: 20             # divergence: NIS summed over the last 20 steps ... (choice)
      divergence_probability: 0.999   # ... above the chi2 quantile of its total dof (choice)
    uav:
      speed: 10.0                                    # V [m/s]
      turn_limit: 0.5235987755982988                 # C [rad/step], 30 degrees (choice)
      initial_x: [250.0, 200.0]                      # one entry per UAV [m]
      initial_y: [250.0, 200.0]
      initial_heading: [0.8726646259971648, 0.5235987755982988]   # 5*pi/18, pi/6 [rad]
      failsafe_steps: 3          # realtime: after 3 steps without a command a UAV orbits at its turn limit (choice)
    measurement:
      delay_variance: 80.0       # s_tau^2 [m^2] (bistatic range sum)
      doppler_variance: 10.0     # s_f^2 [m^2/s^2] (bistatic range rate)
      max_target_speed: 100.0    # validity: |f| <= 2 * 100 + V [m/s]; tau >= |p_i| always (choice)
      detection_probability: 1.0 # per target echo and UAV; below 1 some echoes are missed
      clutter_rate: 0.0          # mean false echoes per UAV per step (Poisson), uniform over the window below
      clutter_delay_window: [0.0, 180000.0]     # [m]
      clutter_doppler_window: [-210.0, 210.0]   # [m/s]
    tracker:                     # many targets (used when M > 1, detection < 1, clutter > 0 or initiation echoes)
      association: gnn           # gnn: every UAV's echoes of a step assigned jointly | jpda (see docs/many_targets.md)
      initiation: prior          # prior: each target's initial estimate given | echoes: tracks born from echoes
      gate_probability: 0.9999   # chi2 (2 dof) gate of an echo for a track
      confirm_hits: 3            # a tentative track is confirmed after 3 steps with echoes ...
      confirm_window: 5          # ... of its last 5 (M of N)
      delete_misses: 10          # deleted after 10 steps in a row without an echo
      birth_uavs: 4              # echoes: UAVs whose echoes must agree to start a track (at most N; 3 lets dense clutter start 60 false tracks a run)
      tentative_weight: 0.25     # a tentative track's weight in the team controller's objective
    gradient:                    # the paper's projected first-order search (choices)
      max_iterations: 20
      max_backtracks: 8
      tolerance: 1.0e-6          # stop when the projected step is below this [rad]
    global_search:               # osa-global / mem-global (choices)
      grid_points: 21            # per UAV, across [-C, C] (3 deg spacing at C = 30 deg). Trade: on 4 seeds x 900
                                 # steps of osa/mem states the polished optimum of 21 points matched an 81-point
                                 # grid's to a mean relative 2e-10 (worst 2e-7, the same worst as 41 points) at a
                                 # quarter of 41 points' cost; the gradient-vs-global gap is unchanged.
      max_candidates: 20000      # beyond grid_points^N, a Sobol set of this size
    receding:                    # osa-rh, the receding-horizon controller (choices; see receding.py)
      horizon: 3                 # steps planned ahead (10 seeds x 900: H = 3 1.7% below osa, H = 5 0.8%, H = 5 terminal 0%)
      objective: sum             # sum | terminal: of the predicted position covariance trace over the horizon; sum-full: whole trace; max-eig: largest eigenvalue of the position covariance, summed
      iterations: 4              # projected-gradient iterations per step
      starts: 2                  # best candidate plans refined (the previous plan, shifted, always one)
      rates: 5                   # constant turn rates per UAV in the candidate lattice
    metrics:
      divergence_threshold: 1000.0   # a run diverged if its final position error exceeds this [m]
      ospa_cutoff: 100.0         # OSPA / GOSPA cut-off c [m] (choice)
      ospa_order: 2.0            # OSPA / GOSPA order p
    system:                      # how the ROS graph runs (ignored by the offline simulation)
      mode: lockstep             # lockstep: sim time, a step closes when its loop has; realtime: wall-clock steps
      rate: 1.0                  # realtime speed-up: a step lasts dt / rate wall seconds
      deadline_fraction: 0.5     # realtime: the base updates at this fraction of a step with what has arrived
      step_timeout: 5.0          # lockstep: wall seconds the base waits for a live UAV, then closes the step without it
      future_steps: 1            # the base drops measurements stamped beyond the collected step + 1
      marker_rate: 10.0          # /visualization arrays per wall second at most (first and last step always); 0: every step
      diagnostics_rate: 1.0      # the base's link statuses per wall second besides every change; 0: every step
    team:                        # who fuses and who steers
      architecture: centralized  # centralized: the base station | decentralized: no base, each UAV its own EKF (docs/decentralized.md)
      links: full                # decentralized: full | ring (UAV i hears i - 1 and i + 1) | range (within comm_range)
      comm_range: 1000.0         # range links: largest peer distance [m] (choice)
      best_response_rounds: 2    # headings: rounds per step, each UAV's best response to its neighbours' intents (choice)
      history_steps: 10          # a measurement later than this many steps is dropped, counted (choice)
      relay_rounds: 1            # packet rounds per step, each relaying one hop further (choice)
      catch_up: true             # a peer heard again gets the records of the steps it was missed (choice)
    faults:                      # fault injection by every UAV node (stream FAULTS, index i); all off by default
      outlier_probability: 0.0
      outlier_sigmas: 50.0
      dropout_probability: 0.0   # (lockstep: each dropped measurement costs one step_timeout)
      nan_probability: 0.0
      delay_bias: 0.0            # [m]
      doppler_bias: 0.0          # [m/s]
      link_loss_probability: 0.0 # decentralized: a directed peer link loses a step's messages (stream LINKS)
      link_outage_uav: 0         # decentralized: UAV K's links all drop (0: none) ...
      link_outage_start: 1       # ... from this step ...
      link_outage_steps: 0       # ... for this many steps
