"""Nonlinear MPC on the analytic model: the OCP, solver presets, the policy and the benchmark."""

from simgap.mpc.ocp import OCPConfig as OCPConfig
from simgap.mpc.ocp import ReachOCP as ReachOCP
from simgap.mpc.policy import MPCPolicy as MPCPolicy
from simgap.mpc.solvers import SOLVERS as SOLVERS
from simgap.mpc.solvers import OCPSolver as OCPSolver
from simgap.mpc.solvers import SolverSpec as SolverSpec

__all__ = ["MPCPolicy", "OCPConfig", "OCPSolver", "ReachOCP", "SOLVERS", "SolverSpec"]
