"""The closed-loop experiment of ``fipp experiment`` (docs/experiment.md)."""
