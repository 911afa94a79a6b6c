"""Matplotlib figures (Agg backend), one module per stage; each a function of results."""

import matplotlib

matplotlib.use("Agg")
