"""Neighbour search: a numba cell list in 2D and 3D, periodic along any axes of a Box."""

from solver.neighbours.cell_list import NeighbourList, find_neighbours, find_neighbours_of

__all__ = ["NeighbourList", "find_neighbours", "find_neighbours_of"]
