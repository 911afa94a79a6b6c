# fipp default configuration. Every setting, its unit and its default.
# A file passed with --config needs only the keys it changes; unknown keys are an error.
# It is read as UTF-8 YAML with YAML 1.2's core scalars: numbers in decimal only (0.25, 1e-3, 42; not
# 1:30, 0x10, 0o17, 017 or 1_000), booleans true/false only (not yes/on); a key given twice is an error.
# tests/test_config.py checks that this file equals the defaults in fipp_cli/config/.

ingest:
  tracker: auto               # where people come from: auto | topic (tracker output) | clouds | scan (detected; docs/detection.md)
  tracks_topic: null          # people-track topic; null = auto-detect by message type
  cloud_topic: null           # sensor_msgs/PointCloud2 topic; null = auto-detect
  scan_topic: null            # sensor_msgs/LaserScan topic for tracker scan; null = auto-detect
  fixed_frame: null           # frame tracks are placed in; null = root of the tf tree, else the tracks' frame
  time_source: header         # header = header.stamp of each message; log = the recording's log time
  dt_s: null                  # s between consecutive frame numbers of a table that has no timestamps (ETH/UCY); HERMES default 1/16
  track_velocity: ground      # velocities in track messages are over the ground (ground) or relative to the tracks' moving frame (frame)
  tf_tolerance_s: 0.5         # s: how far a transform lookup may extrapolate beyond the tf it has
  max_link_speed_mps: 50.0    # m/s: a tf/odometry link moving faster than this (over >= 0.1 s) is a teleport: refused; /tf_static links must not move
  min_track_points: 2         # tracks with fewer rows are dropped
  person_classes: [person, pedestrian, human, walker]  # class labels that are people (case-insensitive; no numeric ids: they differ by detector)
  max_track_range_m: 200.0    # m: positions farther than this from the sensor (tracks in a frame other than the fixed one) are dropped
  max_track_extent_m: 5000.0  # m: positions farther than this from the median position are dropped
  max_person_speed_mps: 12.0  # m/s: a position reached from both neighbours faster than this is dropped; faster velocities are recomputed
  max_dropped_share: 0.1      # refuse the input when more than this share of its positions is dropped
  max_stamp_jitter_s: 2.0     # s: track messages whose header stamp is off the log time by more than this beyond the median offset are dropped
  backward_stamps: sort       # header stamps running backwards: sort (with a warning) or refuse
  salvage: false              # read a cut recording up to the damage (every complete message; damaged MCAP chunks skipped), with a warning
  recorded_tracks: smoothed   # recorded tracks (topic or table): raw = as read; smoothed = a tracker's jumps rejected or split, RTS-smoothed (raw kept in x_raw, y_raw, id_raw)
  smoothing:
    max_step_mps: 5.0         # m/s: a step between consecutive rows of a track faster than this is a tracker's jump
    max_outlier_rows: 2       # a run of at most this many rows between jumps is rejected (its positions filled from the track)
    split_jumps: true         # a jump left between kept rows starts a new track (new id above the largest)
    smooth: true              # RTS-smooth the kept rows (constant-velocity model)
    meas_sigma_m: 0.05        # m: position noise of the recorded tracks
    accel_sigma_mps2: 2.0     # m/s^2: white acceleration of the constant-velocity model
    init_speed_sigma_mps: 100.0 # m/s: velocity uncertainty at a track's first row (diffuse: the first steps decide, no pull towards standing)
  max_people_per_frame: 10000 # guard: refuse a frame with more people than this
  max_frames: 2000000         # guard: refuse more distinct track stamps than this
  max_duration_s: 604800.0    # s: guard: refuse tracks spanning more than this (a week)
  visibility:
    resolution_m: 0.25        # m: cell size of the observed-cell and obstacle maps
    max_range_m: 30.0         # m: LiDAR returns beyond this ground distance are ignored
    azimuth_bins: 720         # sectors around the sensor for free-space (observed) estimation
    ground_max_z_m: 0.25      # m above the sensor's ground plane: lower returns are ground
    obstacle_max_z_m: 2.0     # m: returns between ground_max_z_m and this are obstacle candidates
    person_clearance_m: 0.6   # m: returns this close to a tracked person are the person, not an obstacle
    static_min_hit_ratio: 0.5 # share of observing frames a cell must be hit in to be a static obstacle
    margin_m: 2.0             # m added around the sensor range and the tracks when laying the grid
    max_cells: 16000000       # refuse visibility grids with more cells than this (memory guard)

detect:                       # people from raw LiDAR when there is no tracker output (docs/detection.md)
  cloud:
    min_range_m: 0.5              # nearer returns are the robot itself
    max_range_m: 25.0             # a VLP-16 puts < 10 points on a person beyond ~25 m
    ground_cell_m: 2.0            # coarse cell for the lowest-point samples
    ground_fit_iterations: 3      # trimmed least-squares refits
    ground_inlier_m: 0.15         # sample residual (m) kept by each refit
    ground_local_m: 0.1           # a cell's lowest point within this of the plane is its local ground
    obstacle_min_height_m: 0.2    # points at least this far above the ground are obstacles
    obstacle_max_height_m: 2.3    # ... and at most this (heads up to ~2 m, plus plane error)
    background_cell_m: 0.2        # fixed-frame grid of the occupancy ratio
    background_ratio: 0.5         # a cell occupied in at least this share of the scans that observed it is static
    background_min_observed: 5    # ... and observed at least this many times
    background_azimuth_bins: 1440 # polar bins for free space (rays pass through cells before the first return)
    background_dilate_cells: 1    # grow the static cells by this many cells before removing points
    cluster_cell_m: 0.1           # raster cell; 8-connected cells form one cluster
    cluster_min_points: 3         # smaller clusters are not reported at all
    classifier: model             # model: the learned person classifier (score >= its threshold); rules: the person_* thresholds
    person_min_points: 5
    person_min_height_m: 0.9      # top of the cluster above ground (near people's heads are above the top ring)
    person_max_height_m: 2.2
    person_min_size_m: 0.1        # size = longest side of the cluster's rotated footprint (principal axes)
    person_max_size_m: 1.0
    person_max_width_m: 0.8       # the footprint's shorter side
    person_min_vertical_m: 0.3    # vertical extent of the cluster's points
    split_size_m: 1.1
    centre_offset_m: 0.15
  laser:
    classifier: model             # model: the learned leg classifier (detect.model_path or the packaged one); rules
    segment_dist_m: 0.13          # model: consecutive returns farther apart start a new segment
    leg_threshold: 0.0            # model: a segment scoring at least this is a leg (0: the model's own threshold)
    occupancy: true               # model: no leg where the occupancy map of the returns that are not legs is occupied
    occupancy_max_score: 0.1      # model: the map counts the returns of segments scoring below this
    occupancy_dilate_cells: 0     # model: grow the map's occupied cells by this many cells
    track_min_score: 0.5          # model: tracks scoring below this (or the leg threshold if lower) are dropped
    fill_gaps_s: 1.0              # a track's unseen scans between two detections at most this far apart get rows
    jump_m: 0.08                  # a segment ends where consecutive ranges differ by more than this ...
    jump_ratio: 0.01              # ... plus this share of the range (beams spread with range)
    max_range_m: 15.0             # beyond, legs get < 3 beams at 0.25 deg
    min_points: 2                 # beams in a leg segment (a far or half-hidden leg gets 2)
    leg_min_width_m: 0.02         # segment width (first to last point)
    leg_max_width_m: 0.3
    leg_max_depth_m: 0.15         # a leg is short in range too: range spread within the segment
    pair_max_m: 0.6               # two legs closer than this (centre to centre) are one person
    people_from: scan_pairs       # scan_pairs: legs paired in each scan; leg_tracks: legs tracked, tracks moving together paired
    single_leg_is_person: true    # an unpaired leg (the other occluded) is a person detection, scored lower
    single_leg_weight: 0.5        # ... its score is its leg's times this (a pair's: its legs' mean)
    leg_centre_offset_m: 0.04     # move a leg's centroid away from the sensor (visible arc in front of its axis)
    background_cell_m: 0.15
    background_ratio: 0.5
    background_min_observed: 5
    background_dilate_cells: 1
  score_gate_m: 0.5               # m: a track and a truth position farther apart never match when scoring
  model_path: ""                  # a detector model file (fipp train-detector); "" = the packaged ones
  tracking:
    accel_sigma_mps2: 3.0         # process noise: white acceleration (m/s^2); people turn and dodge
    meas_sigma_m: 0.15            # measurement noise of a detection's x and y (m)
    init_speed_sigma_mps: 1.0     # velocity uncertainty of a new track
    gate_chi2: 9.21               # Mahalanobis gate (chi-square, 2 dof, 99 %)
    gate_max_m: 1.2               # and never farther than this (m)
    confirm_hits: 3               # a tentative track becomes a track after this many detections ...
    tentative_max_gap_s: 0.25     # ... with no gap longer than this (else it is dropped)
    max_coast_s: 1.0              # a confirmed track unseen for longer ends
    min_score: 0.0                # detections below this score are not used
    min_travel_m: 0.3             # tracks whose positions never spread further than this are dropped (static clutter)
    min_track_score: 0.0          # tracks whose detections' mean score is below this are dropped (2D: laser's own)
    smooth: true                  # Rauch-Tung-Striebel backward pass
    relink_max_gap_s: 5.0         # join a track ending and one starting within this ...
    relink_gate_m: 1.0            # ... when the first's constant-velocity prediction lies within this (+ growth) ...
    relink_gate_growth_mps: 0.5   # ... growing by this per second of gap
    relink_max_speed_mps: 2.5     # and the implied speed across the gap is at most this

extract:
  model: langevin             # paper = the equation as printed; langevin = calibrated (docs/flow-model.md); kernel = smoothed-velocity baseline
  velocities: positions       # pedestrian velocities: tracks = as the tracker/table gives them; positions = central differences of positions (m/s)
  fill_gaps_s: 1.0            # s: a track is interpolated at other stamps between two of its rows at most this far apart (0 = off)
  resolution_m: 0.15          # m: flow grid cell size
  margin_m: 2.0               # m added around the tracks' extent when there is no visibility map (tables)
  max_cells: 4000000          # refuse grids with more cells than this (memory guard)
  radius_m: 1.0               # m: h, the radius of influence; pedestrians within it are a cell's neighbours
  kernel_sigma_m: 0.1         # m: Gaussian width of the velocity estimate v at a cell (langevin, kernel)
  kernel_weighting: nearest   # neighbours of v: nearest = the nearest pedestrian(s) only, Gaussian-weighted (default since issue #13, docs/validation.md); distance = Gaussian in distance over all within h; agreement = distance times agreement with the nearest pedestrian's velocity
  agreement_mps: 0.5          # m/s: width of the velocity agreement exp(-|v_j - v_ref|^2 / (2 a^2)) (kernel_weighting: agreement)
  xi: 0.5                     # 1/s: self-propelling coefficient (Behera et al.)
  v_rel: mean                 # sum (as printed) or mean of the neighbours' velocities, m/s (langevin)
  alpha: speed                # alpha = |v_rel| / v_avg with v_avg the frame's mean speed (speed) or |mean velocity| (vector) (langevin)
  alpha_max: 1.0              # upper clip of alpha, dimensionless (langevin)
  force_gain_s: 0.01          # s: the force (per unit mass) acts this long: field = v + force_gain_s * F (langevin)
  max_speed_mps: 4.0          # m/s: speeds above this are capped (langevin, kernel)
  empty_cells: hold           # a visible cell with nobody within h: hold its last estimate (memory) or zero it (langevin, kernel)
  memory_s: 10.0              # s: how long a cell without a fresh estimate (out of view, or empty with hold) keeps its last one
  output_rate_hz: null        # Hz: store at most this many frames per second (the first stamp nearest each 1/rate slot); null = every track stamp
  max_output_frames: 20000    # refuse to store more frames than this (set output_rate_hz)
  max_output_mb: 2000.0       # MB: disk guard of flow.npz (extract stops once the compressed store grows past it); caps fields built in memory (validate) at this raw size
  dynamics_resolution_m: 1.0  # m: cell size of the map of dynamics (fipp_cli/flow/dynamics.py)
  dynamics_bins: 8            # direction sectors per cell of the map (one mixture component each)
  dynamics_tau_s: 600.0       # s: a map observation's weight decays as exp(-age / tau)
  dynamics_min_speed_mps: 0.1 # m/s: slower observations count as still in the map
  dynamics_beta_rad: 1.0      # rad: heading agreement kernel exp(-dtheta^2 / (2 beta^2)) of the map-of-dynamics predictor
  dynamics_speed_pull: 0.0    # share of the heading pull also applied to the speed (0 = keep the own speed)
  dynamics_prior_weight: 2.0  # observations: a map cell's confidence is W / (W + this)
  dynamics_step_s: 0.4        # s: step of the map-of-dynamics predictor
  dynamics_pull_gain: 0.2     # share of the agreed heading pull applied per step (1 = all the way, as CLiFF-LHMP)
  dynamics_unknown: keep      # a predicted step into a cell where nobody was ever seen (walls, beyond the area): keep = go on at the own velocity (CLiFF-LHMP); stop = stop there

validate:
  threshold_m: 0.2            # m: the paper's check passes when the mean reconstruction error is at most this
  min_duration_s: 2.0         # s: tracks shorter than this are not validated
  integrator: rk4             # rk4 or rk2 (midpoint): how pedestrians are moved through the field
  max_step_s: 0.1             # s: longest integration step (frame gaps are split into substeps)
  time_sampling: tracks       # tracks = between frames the people move and the extract model is evaluated where they are (fipp_cli/flow/between.py); advect = frames interpolated along the motion (flow/advect.py); linear = at fixed points (FlowField.sample); hold = latest frame
  sampling: plain             # plain = unknown cells count as 0 m/s (FlowField.sample); normalised = only known cells contribute
  horizons_s: [4.8, 20.0]     # s: forecast horizons (ADE/FDE reported per horizon)
  forecast_stride_s: 4.0      # s between forecast origins t0
  forecast_history_s: 0.0     # s: 0 = forecast through the field frame at t0; > 0 = through the mean of the frames in [t0 - this, t0]
  velocity_window_s: 0.4      # s: current velocity = backward difference of positions over this window (no future data)
  forecast_positions: filtered  # filtered = forecasts start from and build their field of the causal positions ingest keeps (x_filtered, y_filtered: the forward filter alone); smoothed = the smoothed x, y, which use later rows
  blend_tau_s: 2.0            # s: blended predictor weighs the own velocity by exp(-lead/blend_tau_s), the flow by the rest
  loo_max_tracks: 0           # leave-one-out on at most this many tracks, evenly spread over the ids; 0 = every track
  figure_tracks: 40           # tracks drawn in the paths figure
  worst_tracks: 10            # reconstructions listed (and drawn) as the worst tracks, with where they left the track
  departure_m: 0.5            # m: a reconstruction has left its track from the stamp after which it stays farther than this
  jump_speed_mps: 3.0         # m/s: a worst track with a faster step before it was left is labelled "jump"
  gap_s: 1.0                  # s: ... one whose departure follows a gap between rows longer than this, "gap"
  crowd_m: 1.0                # m: ... one with somebody this near when it was left, "crowd" (else "field")
  cliff_min_speed_mps: 0.05   # m/s: CLiFF comparison ignores cells where our mean flow is slower than this
  workers: 1                  # processes for leave-one-out tracks and forecast origins (forked; 1: none); the same numbers

plan:
  planner: astar              # astar | lao | shortest (flow-unaware A*) | rollout (trajectory-rollout baseline)
  cost: fipp                  # fipp = step length + flow term (default, admissible); paper = literal c_g + c_r + c_f; dynamics = the flow term from the map of dynamics (per-cell direction components), fipp's where the map knows nothing
  connectivity: 8             # moves per cell: 4, 8 or 16 (16 adds knight moves)
  robot_radius_m: 0.3         # m: static obstacles are inflated by this radius
  flow_weight: 2.0            # w: weight of the flow term (dimensionless); 0 = flow-unaware
  flow_ref_speed_mps: 1.0     # m/s: flow speed at which a move straight against the flow costs (1 + w) x its length
  flow_saturation_mps: 2.0    # m/s: flow speeds above this count as this (caps noisy estimates)
  counterflow_min_speed_mps: 0.2  # m/s: a path segment is against the flow when the flow opposes it by at least this
  crowd_min_speed_mps: 0.2    # m/s: without tracks, cells with flow at least this fast stand for pedestrians
  robot_speed_mps: 1.0        # m/s: robot speed for timing a path (pedestrian distances along it)
  drift_max_prob: 0.4         # LAO*: largest probability that the flow carries the robot off a move (0 = deterministic)
  drift_speed_mps: 1.0        # LAO*: counter-flow speed (m/s) at which the drift probability reaches drift_max_prob
  lao_epsilon: 1.0e-06        # LAO*: convergence threshold on the largest value change (cost units)
  lao_max_iterations: 1000000 # LAO*: most depth-first traversals
  baseline: true              # also plan flow-unaware A* on the same query and compare in plan.json
  through_time: false         # A* through time (--through-time): a move's flow cost uses the field frame of the time the robot starts it (at robot_speed_mps from the plan time)
  time_horizon_s: 60.0        # s: through time, the field frames up to this long after the plan time (the last one holds after)
  max_sweep_times: 1000       # guard: most plan times of --time all|every:STEP (each plans the query and its baseline)
  rollout:
    max_speed_mps: 1.0        # m/s: largest sampled forward speed
    max_yaw_rate_rps: 1.5     # rad/s: largest sampled turn rate (both directions)
    speed_samples: 6          # forward speeds sampled in [0, max_speed_mps]
    yaw_rate_samples: 15      # turn rates sampled in [-max_yaw_rate_rps, max_yaw_rate_rps]
    horizon_s: 2.0            # s: length of each simulated arc
    step_s: 0.1               # s: integration step of the arcs
    control_period_s: 0.3     # s: how long the chosen arc is followed before replanning
    progress_weight: 1.0      # score per metre of progress towards the goal
    clearance_weight: 2.0     # score lost per metre of intrusion into social_distance_m around a pedestrian
    social_distance_m: 1.0    # m: clearance below which pedestrians are penalised
    pedestrian_radius_m: 0.25 # m: arcs closer than robot_radius_m + this to a predicted pedestrian are refused
    goal_tolerance_m: 0.3     # m: the goal is reached within this distance
    max_time_s: 300.0         # s: the rollout gives up after this simulated time
    prediction: field         # field = pedestrians move with the flow field (own velocity where unknown); velocity = constant velocity

simulate:
  scenario: single-flow       # chaotic, single-flow, double-flow, intersection (generated crowds) or replay (a trajectory table)
  duration_s: 30.0            # s simulated
  rate_hz: 10.0               # Hz: LiDAR revolutions, /tf, tracks and ground truth per second
  seed: 0                     # random seed; crowd, LiDAR and tracker each get a stream split from it
  format: bag                 # container: bag (ROS1, LZ4), ros2 (ROS2 bag folder, mcap storage), ros2-sqlite3, mcap (cdr), mcap-ros1
  start_time_s: 1700000000.0  # s: recording clock (Unix time) of the first frame
  crowd:
    pedestrians: 40           # people in the area at any time (a leaver is replaced by a new one)
    area_length_m: 30.0       # m: walled area along x (the flow direction)
    area_width_m: 20.0        # m: walled area along y
    wall_height_m: 2.0        # m: height of the four walls
    body_height_m: 1.7        # m: body (capsule) height, feet to top of head
    body_radius_m: 0.25       # m: body (capsule) radius
    desired_speed_mps: 1.34   # m/s: mean preferred walking speed (Helbing & Molnar)
    desired_speed_std_mps: 0.26 # m/s: spread of the preferred speeds (clipped to 0.5..1.5 x mean)
    max_speed_factor: 1.3     # speed cap as a multiple of each person's preferred speed
    relaxation_s: 0.5         # s: relaxation time of the driving force
    person_strength_mps2: 2.1 # m/s^2: strength of the repulsion between people
    person_range_m: 0.3       # m: range (decay length) of that repulsion
    anisotropy: 0.35          # weight of people behind relative to people ahead (1 = isotropic)
    contact_stiffness_ps2: 50.0 # 1/s^2: body contact force per metre of overlap
    wall_strength_mps2: 10.0  # m/s^2: strength of the wall repulsion
    wall_range_m: 0.2         # m: range of the wall repulsion
    robot_strength_mps2: 5.0  # m/s^2: strength of the robot's repulsion on people
    robot_radius_m: 0.35      # m: robot radius (for the people avoiding it)
    noise_mps2: 0.3           # m/s^2: standard deviation of a random acceleration per step
    lane_width_m: 6.0         # m: width of each lane of the intersection scenario
    substeps: 2               # social force integration steps per frame
  robot:
    motion: static            # static (stands among the crowd) or moving (drives a rounded-rectangle loop)
    speed_mps: 0.6            # m/s: driving speed of the moving robot
    mount_xyz_m: [0.05, 0.0, 1.0] # m: LiDAR position on base_link (x forward, z up)
  lidar:
    model: vlp16              # vlp16 (raycast LiDAR) or none (no clouds; tracks of everyone within range)
    rings: 16                 # laser rings, evenly spread over the elevations below
    min_elevation_deg: -15.0  # deg: lowest ring
    max_elevation_deg: 15.0   # deg: highest ring
    azimuth_step_deg: 0.2     # deg between firing columns (VLP-16: 0.2 at 10 Hz, 0.4 at 20 Hz)
    min_range_m: 0.4          # m: closer returns are dropped
    max_range_m: 100.0        # m: farther returns are dropped
    range_noise_m: 0.03       # m: standard deviation of the range noise along each ray
    range_resolution_m: 0.002 # m: ranges are quantised to this step (VLP-16 reports 2 mm units); 0 = off
    dropout: 0.02             # share of returns lost at random
    cloud_rate_hz: null       # Hz: point clouds written per second; null = every frame (the tracker sees every frame anyway)
  tracker:
    output: true                # false: a raw-LiDAR recording (no tracker output; fipp simulate --raw)
    frame: velodyne           # frame of the published tracks: velodyne (on the robot, needs tf) or map
    min_hits: 10              # LiDAR returns a body needs to be detected in a frame
    confirm_frames: 3         # consecutive detections before a track is published (and gets its id)
    max_missed_s: 1.0         # s: a track unseen longer than this is dropped; the person gets a new id when seen again
    position_noise_m: 0.05    # m: standard deviation of the detector's position noise (on top of the cluster centroid's bias)
    process_noise_mps2: 1.0   # m/s^2: acceleration noise of the constant-velocity Kalman filter
    detection_range_m: 30.0   # m: people farther than this from the sensor are not detected
    association: nearest      # nearest = detections to predicted tracks by global nearest neighbour (ids can swap); identity = by true identity
    gate_m: 1.0               # m: a detection farther than this from every predicted track starts a new track
    latency_s: 0.03           # s: log time of a track message after its stamp (processing delay)
  replay:
    trajectories: null        # trajectory table for --scenario replay (the formats ingest reads)
    table_format: null        # eth-ucy, hermes, thor or csv
    dt_s: null                # s between consecutive frame numbers of the table (ETH/UCY needs it; HERMES default 1/16)
    start_s: 0.0              # s after the table's first time where the replay starts
    margin_m: 3.0             # m between the trajectories' bounding box and the walls (the robot drives in it)
  clutter:
    count: 0                  # static objects of person size (poles, bins, tables, bushes, parked bicycles); 0 = none
    kinds: [pole, bin, table, bush, bicycle] # drawn round robin, in this order
    min_gap_m: 1.2            # m: free space between objects, and from the robot's stand and route

report:
  compare_planners: [rollout]   # fipp run: planners also run on the query, besides plan.planner and its flow-unaware baseline (plan.baseline)
  query_min_speed_mps: 0.2      # m/s: automatic query: cells of the time-averaged field at least this fast make up the crowd flow
  query_margin_m: 1.0           # m: automatic query: start and goal this far beyond the flow's edges (pulled back into free, seen cells)
  query_min_length_m: 3.0       # m: automatic query: refuse (ask for --start/--goal) when start and goal end up closer than this
  flow_frames: 4                # report: flow frames drawn, evenly spread over the recording (1..12)
  mcap: true                    # write fipp.mcap (Foxglove channels over the recording)
  mcap_arrows_per_axis: 30      # fipp.mcap: at most this many flow arrows along each grid axis per frame
  mcap_min_arrow_speed_mps: 0.05  # m/s: fipp.mcap: no arrows for slower cells

experiment:
  scenarios: [chaotic, single-flow, double-flow, intersection]  # crowd scenarios of the closed-loop study (the simulate layouts)
  planners: [fipp, fipp-lao, tr, shortest]  # fipp (A*), fipp-lao (LAO*), fipp-time (A* through time), tr (trajectory rollout), shortest (flow-unaware A*), orca (ORCA), sf (social-force robot)
  seeds: 10                   # seeds per scenario (episodes per scenario and planner)
  first_seed: 0               # seeds first_seed .. first_seed + seeds - 1 (docs/experiment.md reports 100-119)
  people: null                # pedestrians in the area; null = drawn per seed in people_min..people_max
  people_min: 25              # the paper's 25-50 pedestrians
  people_max: 50
  reactive: true              # pedestrians avoid the robot (social force) as they avoid each other
  robot_radius_m: 0.3         # m: the robot's disc (planners inflate the walls by it; the crowd avoids it)
  max_speed_mps: 1.0          # m/s: the robot's top speed
  max_accel_mps2: 2.0         # m/s^2: largest change of speed
  max_yaw_rate_rps: 1.5       # rad/s: largest turn rate
  step_s: 0.1                 # s: simulation step (the tracker's frame, the crowd's frame)
  replan_s: 0.5               # s: every planner replans this often
  warmup_s: 5.0               # s: the crowd and the tracker run this long with the robot standing at its start
  time_limit_s: 90.0          # s: an episode fails when the goal is not reached by then
  goal_tolerance_m: 0.3       # m: the goal is reached within this distance
  violation_distance_m: 0.5   # m: a social violation is a pedestrian's centre entering this distance of the robot's centre
  start: null                 # [x, y] m: fixed start for every seed (with goal); null = random per seed
  goal: null                  # [x, y] m: fixed goal
  wall_margin_m: 2.0          # m: random starts and goals keep this far from the walls
  min_start_goal_m: 12.0      # m: random start and goal at least this far apart (across the crowd)
  flow_resolution_m: 0.25     # m: the flow field's (and the grid planners') cell size in the loop
  lookahead_m: 1.0            # m: pure pursuit look-ahead of the grid planners' path follower
  safety_horizon_s: 1.0       # s: the follower slows (1, 1/2, 1/4, 0 x speed) so no tracked person comes within robot + pedestrian radius over this time; 0 = off
  social_weight: 0.5          # social cost per metre at a tracked pedestrian's position (Gaussian, sum over people); 0 = flow cost only; chosen on seeds 0-19 (docs/experiment.md)
  social_sigma_m: 0.6         # m: width of that Gaussian
  social_horizon_s: 1.0       # s: also place each pedestrian this far ahead at constant velocity (frozen-frame planners)
  time_frame_s: 1.0           # s: fipp-time: spacing of the forecast frames
  time_horizon_s: 8.0         # s: fipp-time: forecast this far (then the last forecast frame holds)
  time_forecast: field        # fipp-time beyond now, the people: field = moved through the current field; dynamics = the map-of-dynamics predictor (docs/experiment.md)
  time_unknown: zero          # fipp-time beyond now, cells the current field does not know: zero = 0 m/s; dynamics = the map's usual motion
  occlusion: true             # the robot's sensor sees only people not hidden behind others or walls (2D angular test, experiment/occlusion.py); false = it sees through them (--no-occlusion)
  occlusion_min_visible: 0.5  # share of a person's angular width in view for a detection (partial occlusion rule), in (0, 1]
  # baselines (ORCA, social force)
  orca_time_horizon_s: 3.0    # s, ORCA: avoid each tracked person for this long
  orca_wall_horizon_s: 1.0    # s, ORCA: and the walls for this long
  orca_neighbour_m: 6.0       # m, ORCA: people farther away are ignored
  orca_max_neighbours: 10     # ORCA: the nearest ones only
  orca_margin_m: 0.05         # m, ORCA: added to robot_radius_m + plan.rollout.pedestrian_radius_m
  orca_responsibility: 1.0    # ORCA: the robot's share of each avoidance (0.5 reciprocal ORCA, 1 = VO: people may not yield)
  # local control
  local_control: orca         # local layer of fipp, fipp-lao, fipp-time: orca = ORCA toward the pure-pursuit target with the orca_* settings; safety = pure pursuit + the stop/slow layer (safety_horizon_s) (docs/experiment.md, "Local control")
  flow_weight: 0.25           # the flow term's weight of the grid planners in the loop (null: plan.flow_weight); chosen on seeds 0-19 with local_control orca
  smooth_path: false          # the grid planners' path pulled taut where a straight segment costs no more (plan/smooth.py)
  workers: 0                  # worker processes; 0 = one per core
  bootstrap_resamples: 2000   # resamples of the 95 % bootstrap intervals
  mcap: true                  # write experiment.mcap (one episode per scenario)
  report: true                # write report.html, report.md and their figures
  replay_queries: 10          # --recording: start/goal pairs drawn per recording
  replay_min_people: 3        # --recording: a start time needs at least this many tracked people in view
  max_people: 200             # guard: pedestrians per episode (the social force costs people^2 pair forces per step)
  max_episodes: 10000         # guard: scenarios x planners x seeds (replay: planners x replay_queries)
  max_episode_steps: 100000   # guard: (warmup_s + time_limit_s) / step_s of one episode
