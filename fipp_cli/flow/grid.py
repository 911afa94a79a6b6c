"""The grid geometry of flow fields: :mod:`fipp_cli.grid`, re-exported here.

``Grid`` lives a floor below ``flow`` because ``schema.VisibilityMap`` (beneath every stage) lays its map on one.
"""

from __future__ import annotations

from ..grid import LOCAL_ORIGIN_UNIT_M, MIN_CELLS_ACROSS, Grid, check_cell_size

__all__ = ["LOCAL_ORIGIN_UNIT_M", "MIN_CELLS_ACROSS", "Grid", "check_cell_size"]
