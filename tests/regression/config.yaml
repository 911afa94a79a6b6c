# Settings of the regression gate (tests/regression/test_regression.py, scripts/update_baselines.sh).
# Only what differs from configs/default.yaml, to keep the gate fast on a 2-core machine:
validate:
  loo_max_tracks: 8           # leave-one-out on 8 tracks evenly spread over the ids (default: every track;
                              # each one rebuilds the field over its lifespan, the slow part of the job)
  horizons_s: [4.8]           # the 20 s horizon has no case in these 20 s recordings
