"""Linear solvers: pyamg-preconditioned Krylov methods behind one interface."""

from solver.linalg._smoothers import load_sweeps
from solver.linalg.krylov import KRYLOV_METHODS, PRECONDITIONERS, LinearSolver, SolveInfo

__all__ = ["KRYLOV_METHODS", "PRECONDITIONERS", "LinearSolver", "SolveInfo", "load_sweeps"]
