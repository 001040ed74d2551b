"""The result of a trajectory optimisation: a Trajectory plus the solver's statistics."""

from __future__ import annotations

from dataclasses import dataclass, field

from brachium.trajectory import Trajectory

#: Ipopt's statuses when a signal stopped it: CasADi's interface checks for signals between
#: iterations and ends the solve with one of these, returning normally
INTERRUPTED_STATUSES = ("User_Requested_Stop", "NonIpopt_Exception_Thrown")


@dataclass(frozen=True)
class SolverOptions:
    """Ipopt settings.

    Attributes:
        tol: Ipopt's convergence tolerance.
        max_iter: iteration limit.
        hessian: ``exact`` or ``limited-memory``.
        linear_solver: Ipopt's linear solver (``mumps`` is bundled with CasADi).
        print_progress: one line per iteration (objective, infeasibility) to stderr.
        expand: expand the MX graph to SX before solving: each iteration is faster, building
            the solver (its symbolic Hessian) much slower; pays off only for many solves.
        compiled: evaluate the NLP's functions (objective, constraints and their derivatives)
            as compiled C, cached on disk by the content of the problem: the first solve of a
            problem compiles for seconds (Hermite–Simpson 100: reach 1.7 s, circle 6.9 s),
            every later one (same task, scheme, mesh and numbers, in any process) loads the
            library in milliseconds, and the whole ``solve`` takes about half the time of the
            virtual machine's (docs/performance.md). Same iterations and objective. Without a
            compiler: CasADi's virtual machine with a warning. Ignores ``expand``.
    """

    tol: float = 1e-8
    max_iter: int = 1000
    hessian: str = "exact"
    linear_solver: str = "mumps"
    print_progress: bool = False
    expand: bool = False
    compiled: bool = False


@dataclass(frozen=True, eq=False)
class Solution:
    """A solved (or failed) problem.

    ``trajectory`` holds the optimum or, if ``success`` is False, the last iterate, with
    ``trajectory.complete`` False in that case.
    """

    trajectory: Trajectory
    success: bool
    status: str
    iterations: int
    solve_time_s: float
    build_time_s: float
    objective: float
    cost_terms: dict[str, float]
    max_constraint_violation: float
    dynamic_consistency_error: float
    metrics: dict[str, float] = field(default_factory=dict)
    scheme: str = ""
    intervals: int = 0
    history: list[tuple[int, float, float]] = field(default_factory=list)
    #: whether the NLP's functions ran as compiled C (``SolverOptions(compiled=True)`` with a
    #: compiler), not CasADi's virtual machine
    compiled: bool = False

    @property
    def interrupted(self) -> bool:
        """Whether a signal (Ctrl-C, SIGTERM) stopped the solve: the result is neither an
        optimum nor a solver failure (:data:`INTERRUPTED_STATUSES`)."""
        return self.status in INTERRUPTED_STATUSES
