"""The exact geometry: the nominal part, exact projection, drop-cutter, the XY grids, and the
numba kernels under them."""
