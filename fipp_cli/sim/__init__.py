"""Crowd simulation (social force or replayed trajectories), LiDAR raycasting with open3d,
a tracker-like model, and the recordings ``fipp simulate`` writes from them."""
