"""fipp: Dense Crowd Flow-Informed Path Planning on recorded LiDAR sessions."""

__version__ = "0.1.0"
