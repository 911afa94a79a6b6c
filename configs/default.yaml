# fipp default configuration. Every setting, its unit and its default.
# A file passed with --config needs only the keys it changes; unknown keys are an error.
# tests/test_config.py checks that this file equals the defaults in fipp_cli/config/.

ingest:
  tracks_topic: null          # people-track topic; null = auto-detect by message type
  cloud_topic: null           # sensor_msgs/PointCloud2 topic; null = auto-detect
  fixed_frame: null           # frame tracks are placed in; null = root of the tf tree, else the tracks' frame
  time_source: header         # header = header.stamp of each message; log = the recording's log time
  dt_s: null                  # s between consecutive frame numbers of a table that has no timestamps (ETH/UCY); HERMES default 1/16
  tf_tolerance_s: 0.5         # s: how far a transform lookup may extrapolate beyond the tf it has
  min_track_points: 2         # tracks with fewer rows are dropped
  visibility:
    resolution_m: 0.25        # m: cell size of the observed-cell and obstacle maps
    max_range_m: 30.0         # m: LiDAR returns beyond this ground distance are ignored
    azimuth_bins: 720         # sectors around the sensor for free-space (observed) estimation
    ground_max_z_m: 0.25      # m above the sensor's ground plane: lower returns are ground
    obstacle_max_z_m: 2.0     # m: returns between ground_max_z_m and this are obstacle candidates
    person_clearance_m: 0.6   # m: returns this close to a tracked person are the person, not an obstacle
    static_min_hit_ratio: 0.5 # share of observing frames a cell must be hit in to be a static obstacle
    margin_m: 2.0             # m added around the sensor range and the tracks when laying the grid

extract: {}

validate:
  threshold_m: 0.2            # m: the paper's check passes when the mean reconstruction error is at most this
  min_duration_s: 2.0         # s: tracks shorter than this are not validated
  integrator: rk4             # rk4 or rk2 (midpoint): how pedestrians are moved through the field
  max_step_s: 0.1             # s: longest integration step (frame gaps are split into substeps)
  horizons_s: [4.8, 20.0]     # s: forecast horizons (ADE/FDE reported per horizon)
  forecast_stride_s: 4.0      # s between forecast origins t0
  velocity_window_s: 0.4      # s: current velocity = backward difference of positions over this window (no future data)
  blend_tau_s: 2.0            # s: blended predictor weighs the own velocity by exp(-lead/blend_tau_s), the flow by the rest
  loo_max_tracks: 0           # leave-one-out on at most this many tracks, evenly spread over the ids; 0 = every track
  figure_tracks: 40           # tracks drawn in the paths figure
  cliff_min_speed_mps: 0.05   # m/s: CLiFF comparison ignores cells where our mean flow is slower than this

plan: {}

simulate: {}
