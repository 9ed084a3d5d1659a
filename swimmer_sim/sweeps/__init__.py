"""Design-space sweeps: fluid x mass x gait x frequency grids of periodic orbits.

One idea per module, no ROS:

* :mod:`.grid`: the axes of a sweep, validated, and its cases with a stable grid index, cut
  into fixed blocks of at most :data:`~.grid.BLOCK_SIZE` points (the unit of every solver call);
* :mod:`.compute`: a range of blocks -> rows (pure; what a Dask worker runs);
* :mod:`.table`: the column set, the Parquet / CSV / JSON writers and readers, the metadata;
* :mod:`.run`: execution (in-process, a Dask ``LocalCluster``, an existing Dask scheduler),
  part files as chunks finish, resume, progress;
* :mod:`.plot`: the direction phase diagram (``swimmer-sim sweep-plot``).

See ``docs/SWEEPS.md``.
"""

from .grid import BLOCK_SIZE, Grid, GridError

__all__ = ["BLOCK_SIZE", "Grid", "GridError"]
