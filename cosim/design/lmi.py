"""The convex synthesis of Section 3.2: (37) with the structure (41), (42), (43), solved by cvxpy
with CLARABEL; F = Y X2^-1 and L1 = beta B E. An LQR cross-check with python-control.

Readings (stated, because the printed equations admit more than one):

* (42) prints the off-diagonal block as ``QX2 - RY``, which does not conform (Q X2 is n x n,
  R Y is l x n). It is read as the standard LQR inequality with the stacked block
  ``[Q^(1/2) X2; R^(1/2) Y]``, the Schur complement of
  ``(A - B_v F)X2 + X2(A - B_v F)ᵀ + X2 Q X2 + Yᵀ R Y < 0``.
* (41): ``P B = (EC)ᵀ`` with ``EC B = I`` forces ``P2 = I`` in the canonical coordinates (see
  :func:`cosim.design.uio.canonical_N`). With ``X12`` a free matrix the term
  ``L1 C X1 = beta B X12 Bᵀ`` would be bilinear; the convex reading is ``X12 = kappa I_m``
  (``X1 = kappa P^-1`` for ``P2 = I``, i.e. ``kappa X1^-1`` satisfies ``P B = (EC)ᵀ``), and
  ``L1 C X1 = (beta kappa) B Bᵀ`` with ``beta_kappa = beta kappa`` as the decision variable.
  Decision variables: ``X11``, ``kappa``, ``X2``, ``beta_kappa``, ``Y``, ``Z``;
  ``beta = beta_kappa / kappa``.
* An optional bound on the airspeed feed-through ``|(F + G C A) w| <= b``, ``w = H e_V`` (not in
  the paper; :mod:`cosim.design.options`): ``F w = Y X2⁻¹ w`` is not affine in ``(X2, Y)``. With
  ``|F w| <= ||Y X2^-1/2|| |X2^-1/2 w|``, the two LMIs ``[[X2, w], [wᵀ, nu]] >= 0``
  (``wᵀ X2⁻¹ w <= nu``) and ``[[X2, Yᵀ], [Y, sigma I]] >= 0`` (``||Y X2^-1/2||² <= sigma``) with
  ``sigma nu = (b - |G C A w|)²`` give ``|(F + G C A) w| <= b``. They are affine in ``(X2, Y)``
  for a fixed ``nu``; the pipeline searches ``nu`` on a logarithmic grid for the smallest feasible
  ``gamma_2``. Sufficient, not necessary.
* Strict inequalities ``M < 0`` are imposed as ``M <= -MARGIN I`` (and ``X > 0`` as
  ``X >= MARGIN I``; ``kappa, beta_kappa >= MARGIN``).
* ``beta <= BETA_MAX`` (our bound, see below).
* An optional bound on the size of the state-feedback gain, ``||F||_2 <= b`` (spectral norm, design
  coordinates; not in the paper): with a new variable ``t > 0``, ``X2 >= t I`` and ``[[X2, Yᵀ], [Y,
  b² t I]] >= 0``. The second is ``Y X2⁻¹ Yᵀ <= b² t I`` (Schur complement), i.e. ``|F x|² <= b² t``
  on the ellipsoid ``xᵀ X2⁻¹ x <= 1``, which contains the ball of radius ``sqrt(t)`` by the first;
  so ``|F x| <= b |x|`` for every ``x``. It is sufficient, not necessary (the achieved ``||F||_2``
  may stay below ``b``), and affine in ``(X2, Y, t)``. The form is that of the constraint on the
  control input in state-feedback synthesis (Boyd, El Ghaoui, Feron and Balakrishnan, *Linear Matrix
  Inequalities in System and Control Theory*, SIAM 1994, Chapter 7), with a ball inside the
  ellipsoid in place of a set of initial states; the derivation above stands on its own.
"""

import os
import threading
import time
import warnings
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import numpy as np

from cosim.design.robustness import closed_loop
from cosim.design.uio import build_observer, canonical_N

#: The margin that turns each strict LMI into a non-strict one the solver can take.
MARGIN = 1e-6
#: Upper bound on the observer gain beta of (40), imposed as beta_kappa <= BETA_MAX kappa (affine).
#: Not from the paper: without it the optimum drives kappa to its margin and beta to ~3e6 (a
#: high-gain observer whose fast poles sit near -beta rad/s). 50 keeps those poles an order of
#: magnitude inside a 120 Hz controller's Nyquist rate (377 rad/s).
BETA_MAX = 50.0
#: The only solver status accepted (cvxpy's SOLUTION_PRESENT also holds "optimal_inaccurate").
ACCEPTED_STATUS = "optimal"
SOLVER = "CLARABEL"
#: CLARABEL's static regularization constants tried, in order, when its default (1e-8) gives up.
REGULARIZATION_RETRIES = (1e-7, 1e-6, 1e-5, 1e-4)
#: The statuses that are retried with them.
RETRY_STATUSES = ("solver_error", "optimal_inaccurate")
#: A regularized solution is accepted when every rebuilt LMI's largest eigenvalue is below this
#: fraction of the LMI's norm (the solver's own relative feasibility tolerance is 1e-8).
RESIDUAL_RTOL = 1e-7


class SynthesisError(RuntimeError):
    """The solver did not return an accurate solution."""


_EXECUTOR = None
_EXECUTOR_LOCK = threading.Lock()


def _forget_executor():
    """In a forked child: the parent's solver thread did not come along, so its executor would
    queue work for nobody. Start afresh (cosim.infra.parallel forks its workers)."""
    global _EXECUTOR, _EXECUTOR_LOCK
    _EXECUTOR, _EXECUTOR_LOCK = None, threading.Lock()


os.register_at_fork(after_in_child=_forget_executor)


def _executor():
    """One background thread for solver calls (SCS and CLARABEL release the GIL while they
    solve)."""
    global _EXECUTOR
    with _EXECUTOR_LOCK:
        if _EXECUTOR is None:
            _EXECUTOR = ThreadPoolExecutor(max_workers=1, thread_name_prefix="cosim-lmi")
        return _EXECUTOR


class PendingStatus:
    """A feasibility solve running in the background (:meth:`Synthesis.start_status`)."""

    def __init__(self, future, chain, inverse_data):
        self._future, self._chain, self._inverse = future, chain, inverse_data

    def result(self):
        """The cvxpy status string, "solver_error" when the solver gave up (as
        :meth:`Synthesis.status`)."""
        import cvxpy as cp

        try:
            raw = self._future.result()
        except cp.error.SolverError:
            return "solver_error"
        # What Problem.unpack_results does to the raw result, without writing the variables' values.
        solution = self._chain.invert(raw, self._inverse)
        return "solver_error" if solution.status in cp.settings.ERROR else solution.status


def _sym(M):
    return 0.5 * (M + M.T)


def _sqrt_psd(M):
    w, V = np.linalg.eigh(_sym(M))
    return V @ np.diag(np.sqrt(np.clip(w, 0.0, None))) @ V.T


@dataclass
class LMISolution:
    """A solved synthesis: gains, decision variables and solver facts."""

    F: np.ndarray
    beta: float
    kappa: float
    X1: np.ndarray
    X11: np.ndarray
    X12: np.ndarray
    X2: np.ndarray
    Y: np.ndarray
    Z: np.ndarray
    N: np.ndarray
    gamma_2: float
    status: str
    solve_time_s: float
    objective: float


def solution_from_artifact(lmi_solution, F):
    """An :class:`LMISolution` from an artifact's ``lmi_solution`` block and its ``F``."""
    d = lmi_solution
    return LMISolution(
        F=np.asarray(F, dtype=float),
        beta=float(d["beta"]),
        kappa=float(d["kappa"]),
        X1=np.asarray(d["X1"], dtype=float),
        X11=np.asarray(d["X11"], dtype=float),
        X12=np.asarray(d["X12"], dtype=float),
        X2=np.asarray(d["X2"], dtype=float),
        Y=np.asarray(d["Y"], dtype=float),
        Z=np.asarray(d["Z"], dtype=float),
        N=np.asarray(d["N"], dtype=float),
        gamma_2=float(d["gamma_2"]),
        status="optimal",
        solve_time_s=float("nan"),
        objective=float("nan"),
    )


class Synthesis:
    """The problem (37), (41), (42), (43) for one design plant, with ``gamma_2`` a parameter so
    that bisection re-solves without recompiling.

    Parameters
    ----------
    plant : DesignPlant
    G : ndarray (l x p)
    E : ndarray (m x p), with ``E C B = I`` exactly
    Q, R : ndarray, LQR weights in design coordinates
    include_37 : bool
        False solves (42), (43) alone (the pure LQR problem, used for the cross-check).
    beta_max : float
        Upper bound on ``beta`` (see :data:`BETA_MAX`).
    gamma_free : bool
        True makes ``gamma_2**2`` a decision variable and the objective ``min gamma_2**2`` (the
        constraints are affine in it), for :meth:`smallest_gamma_2`; :meth:`status` and
        :meth:`solve` are then not available.
    gain_bound : float, optional
        ``b > 0``: add the constraints that give ``||F||_2 <= b`` (spectral norm of ``F = Y X2⁻¹``,
        design coordinates; module docstring). None: no bound (the paper's problem).
    feedthrough_bound : float, optional
        ``b > 0``: add the airspeed feed-through bound ``|(F + G C A) w| <= b`` along
        ``feedthrough_direction`` ``w`` (``H e_V``; module docstring). None: no bound.
    feedthrough_direction : ndarray (n,), optional
        ``w``; required with ``feedthrough_bound``.
    feedthrough_nu : float, optional
        ``nu > 0`` of the bound's two LMIs (the bound on ``wᵀ X2⁻¹ w``); required with
        ``feedthrough_bound`` (the pipeline searches it).
    """

    def __init__(
        self,
        plant,
        G,
        E,
        Q,
        R,
        include_37=True,
        beta_max=BETA_MAX,
        gamma_free=False,
        gain_bound=None,
        feedthrough_bound=None,
        feedthrough_direction=None,
        feedthrough_nu=None,
    ):
        A, B, C, B_v, l = plant.A, plant.B, plant.C, plant.B_v, plant.l
        n, m = B.shape
        self.plant, self.G, self.E, self.Q, self.R = plant, G, E, Q, R
        self.regularization = None
        EC = E @ C
        self.N = canonical_N(B, EC)
        Ni = np.linalg.inv(self.N)
        k = n - m
        import cvxpy as cp  # here, not at the top: a run with the paper's gains never needs it

        self.X11 = cp.Variable((k, k), symmetric=True)
        self.X2 = cp.Variable((n, n), symmetric=True)
        self.Y = cp.Variable((l, n))
        self.Z = cp.Variable((n, n), symmetric=True)
        self.kappa = cp.Variable(nonneg=True)
        self.beta_kappa = cp.Variable(nonneg=True)
        self.gamma_sq = cp.Variable(nonneg=True) if gamma_free else cp.Parameter(nonneg=True)
        X1 = Ni[:, :k] @ self.X11 @ Ni[:, :k].T + self.kappa * (
            Ni[:, k:] @ Ni[:, k:].T
        )  # (41), X12 = kappa I
        X2, Y = self.X2, self.Y
        In = np.eye(n)
        cons = [
            self.X11 >> MARGIN * np.eye(k),
            X2 >> MARGIN * In,
            self.kappa >= MARGIN,
            self.beta_kappa >= MARGIN,
            self.beta_kappa <= beta_max * self.kappa,
        ]

        self.gain_bound = None if gain_bound is None else float(gain_bound)
        if gain_bound is not None:
            t = cp.Variable(nonneg=True)
            size = cp.bmat([[X2, Y.T], [Y, (self.gain_bound**2) * t * np.eye(l)]])
            cons += [t >= MARGIN, X2 >> t * In, _sym(size) >> 0]
        self.feedthrough_bound = None if feedthrough_bound is None else float(feedthrough_bound)
        self.feedthrough_nu = None if feedthrough_nu is None else float(feedthrough_nu)
        if feedthrough_bound is not None:
            w = np.asarray(feedthrough_direction, dtype=float).reshape(n, 1)
            room = self.feedthrough_bound - float(np.linalg.norm(G @ C @ A @ w))
            if room <= 0.0 or self.feedthrough_nu is None or self.feedthrough_nu <= 0.0:
                raise ValueError(
                    "the feed-through bound needs b > |G C A w| and nu > 0 "
                    f"(b = {feedthrough_bound}, |G C A w| = {np.linalg.norm(G @ C @ A @ w):.4g})"
                )
            nu = self.feedthrough_nu
            # |F w| <= ||Y X2^-1/2|| |X2^-1/2 w| <= sqrt(sigma nu) = b - |G C A w|, so
            # |(F + G C A) w| <= b: two LMIs affine in (X2, Y) for a fixed nu (module docstring).
            sigma = room**2 / nu
            cons += [
                _sym(cp.bmat([[X2, w], [w.T, np.array([[nu]])]])) >> 0,
                _sym(cp.bmat([[X2, Y.T], [Y, sigma * np.eye(l)]])) >> 0,
            ]
        Qh, Rh = _sqrt_psd(Q), _sqrt_psd(R)
        lqr = cp.bmat(
            [
                [A @ X2 + X2 @ A.T - B_v @ Y - Y.T @ B_v.T, X2 @ Qh, Y.T @ Rh],
                [Qh @ X2, -In, np.zeros((n, l))],
                [Rh @ Y, np.zeros((l, n)), -np.eye(l)],
            ]
        )
        cons.append(_sym(lqr) << -MARGIN * np.eye(2 * n + l))  # (42)
        slack = cp.bmat([[-self.Z, In], [In, -X2]])
        cons.append(_sym(slack) << -MARGIN * np.eye(2 * n))  # (43)

        if include_37:
            obs0 = build_observer(A, B, C, E, beta=0.0)  # A_h and H; beta enters below
            A_h = obs0.A_h
            A_c = (In - B_v @ G @ C) @ A
            BBt = B @ B.T
            _, Ba, _, _ = closed_loop(
                plant, obs0, G, np.zeros((l, n))
            )  # B~_a does not depend on F, L1
            q = Ba.shape[1]
            GCA = G @ C @ A
            tl = A_h @ X1 + X1 @ A_h.T - 2 * self.beta_kappa * BBt  # A0 X1 + X1 A0ᵀ
            bl = A_c @ X1 - A_h @ X1 + self.beta_kappa * BBt  # (A_c - A0) X1
            br = A_c @ X2 + X2 @ A_c.T - B_v @ Y - Y.T @ B_v.T  # Theta of (39)
            AX = cp.bmat([[tl, bl.T], [bl, br]])
            CX = cp.bmat([[X1, X2], [GCA @ X1, GCA @ X2 + Y], [X1, X2]])  # (38)
            r = CX.shape[0]
            brl = cp.bmat(
                [
                    [AX, Ba, CX.T],
                    [Ba.T, -self.gamma_sq * np.eye(q), np.zeros((q, r))],
                    [CX, np.zeros((r, q)), -np.eye(r)],
                ]
            )
            cons.append(_sym(brl) << -MARGIN * np.eye(2 * n + q + r))  # (37)
        self.include_37 = include_37
        self.X1_expr = X1
        # One compiled problem serves both uses: weight 1 minimises trace(Z), weight 0 is the
        # pure feasibility problem used by the bisection.
        self.weight = cp.Parameter(nonneg=True, value=1.0)
        objective = self.gamma_sq if gamma_free else self.weight * cp.trace(self.Z)
        self.problem = cp.Problem(cp.Minimize(objective), cons)
        self._other_problems = {}  # solver name -> the same problem, compiled for that solver

    def _require(self, gamma_free):
        import cvxpy as cp

        if isinstance(self.gamma_sq, cp.Variable) != gamma_free:
            raise ValueError(f"this method needs a Synthesis built with gamma_free={gamma_free}")

    def smallest_gamma_2(self):
        """Minimise ``gamma_2**2`` subject to (37), (41)-(43) (needs ``gamma_free=True``).

        Returns ``(status, gamma_2)``, ``gamma_2`` None unless the status is "optimal". An optimal
        status carries a dual certificate: no ``gamma_2`` below the returned one (to the solver's
        gap tolerance) is feasible.
        """
        self._require(gamma_free=True)
        status = self._solve_status(SOLVER, retry=True)
        if status != ACCEPTED_STATUS:
            return status, None
        return status, float(np.sqrt(self.gamma_sq.value))

    def status(self, gamma_2, solver=SOLVER):
        """Status of the feasibility problem (same constraints, no objective) at ``gamma_2``:
        a cvxpy status string, or "solver_error" when the solver gave up."""
        self._require(gamma_free=False)
        self.gamma_sq.value = float(gamma_2) ** 2
        self.weight.value = 0.0
        return self._solve_status(solver)

    def start_status(self, gamma_2, solver=SOLVER):
        """:meth:`status` at ``gamma_2`` with ``solver``, its solve running in a background thread.

        The problem is compiled here, in the calling thread (cvxpy's compilation is not thread
        safe): for CLARABEL it is this problem, whose compiled form later solves reuse; for another
        solver a second ``cp.Problem`` over the same objective and constraints, since compiling this
        one for another solver would discard its compiled CLARABEL form. Only the solver's call runs
        in the thread, on the data compiled here (later parameter changes do not reach it), with
        ``Problem.solve``'s arguments (warm start on, not verbose, no options) and a fresh solver
        cache: the data, solver and options of ``status(gamma_2, solver)``, hence its status.
        (A cached CLARABEL solver is never reused anyway: Clarabel refuses data updates when its
        presolve or chordal decomposition is on, and both are by default.)

        Returns
        -------
        PendingStatus
            Its ``result()`` waits for the solve and returns the status.
        """
        self._require(gamma_free=False)
        self.gamma_sq.value = float(gamma_2) ** 2
        self.weight.value = 0.0
        import cvxpy as cp

        if solver == SOLVER:
            problem = self.problem
        else:
            problem = self._other_problems.setdefault(
                solver, cp.Problem(self.problem.objective, self.problem.constraints)
            )
        data, chain, inverse_data = problem.get_problem_data(solver=solver, solver_opts={})
        future = _executor().submit(chain.solver.solve_via_data, data, True, False, {}, {})
        return PendingStatus(future, chain, inverse_data)

    def compile(self, solver=SOLVER):
        """Compile the problem for ``solver`` now (its solves then reuse it; the data are the
        same)."""
        self.problem.get_problem_data(solver=solver, solver_opts={})

    def _solve_status(self, solver, retry=False):
        """Solve the compiled problem; its cvxpy status, or "solver_error" when the solver gave
        up.

        With ``retry`` (the optimisations: min gamma_2 and min trace(Z); not the feasibility
        checks, whose background form :meth:`start_status` must give the same status), when
        CLARABEL gives up with its default settings the solve is retried with a larger static
        regularization of its KKT system (:data:`REGULARIZATION_RETRIES`), which is what fails on
        the badly scaled problems of small stabilizer weights (issue 20: W = (1, 0.01) gives
        solver_error at the default 1e-8 and "optimal" at 1e-7 and 1e-6 with the same F to 3
        digits). ``self.regularization`` records the constant of the last solve (None: the
        default); a solution is accepted only as "optimal", and :meth:`solve` then checks the
        rebuilt LMIs' residuals."""
        self.regularization = None
        status = self._solve_once(solver, {})
        if retry and status in RETRY_STATUSES and solver == SOLVER:
            for constant in REGULARIZATION_RETRIES:
                retried = self._solve_once(solver, {"static_regularization_constant": constant})
                if retried not in RETRY_STATUSES:
                    self.regularization, status = constant, retried
                    break
        return status

    def _solve_once(self, solver, options):
        import cvxpy as cp

        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", UserWarning)  # the status says it
                self.problem.solve(solver=solver, **options)
        except cp.error.SolverError:
            return "solver_error"
        return self.problem.status

    def solve(self, gamma_2):
        """Minimise trace(Z) at ``gamma_2``. Returns ``(status, LMISolution or None)``; only
        "optimal" yields a solution ("optimal_inaccurate" is refused)."""
        self._require(gamma_free=False)
        self.gamma_sq.value = float(gamma_2) ** 2
        self.weight.value = 1.0
        t0 = time.perf_counter()
        status = self._solve_status(SOLVER, retry=True)
        elapsed = time.perf_counter() - t0
        if status != ACCEPTED_STATUS:
            return status, None
        values = (self.kappa.value, self.beta_kappa.value, self.X2.value, self.Y.value)
        if any(v is None or not np.all(np.isfinite(v)) for v in values) or not (
            float(self.kappa.value) > 0.0
        ):
            return "optimal without a usable solution (kappa 0 or non-finite values)", None
        X2 = _sym(self.X2.value)
        Y = self.Y.value
        kappa = float(self.kappa.value)
        beta = float(self.beta_kappa.value) / kappa if self.include_37 else float("nan")
        solution = LMISolution(
            F=Y @ np.linalg.inv(X2),
            beta=beta,
            kappa=kappa,
            X1=_sym(self.X1_expr.value),
            X11=_sym(self.X11.value),
            X12=kappa * np.eye(self.plant.B.shape[1]),
            X2=X2,
            Y=Y,
            Z=_sym(self.Z.value),
            N=self.N,
            gamma_2=float(gamma_2),
            status=status,
            solve_time_s=elapsed,
            objective=float(self.problem.value),
        )
        if self.regularization is not None and self.include_37:
            mats = lmi_matrices(self.plant, self.G, self.E, self.Q, self.R, solution)
            worst = max(
                float(np.linalg.eigvalsh(_sym(M)).max()) / np.linalg.norm(M, 2)
                for M in mats.values()
            )
            if not worst < RESIDUAL_RTOL:
                return f"regularized solve not certified (relative LMI residual {worst:.3g})", None
        return status, solution


def lmi_matrices(plant, G, E, Q, R, sol):
    """The numeric LMI matrices (37), (42), (43) at a solution, rebuilt from ``F`` and ``beta``
    (not from the solver's expressions), for residual checks: each must be negative definite."""
    A, B, C, B_v, l = plant.A, plant.B, plant.C, plant.B_v, plant.l
    n = A.shape[0]
    obs = build_observer(A, B, C, E, sol.beta)
    Aa, Ba, Ca, _ = closed_loop(plant, obs, G, sol.F)
    X = np.block([[sol.X1, np.zeros((n, n))], [np.zeros((n, n)), sol.X2]])
    q, r = Ba.shape[1], Ca.shape[0]
    m37 = np.block(
        [
            [Aa @ X + X @ Aa.T, Ba, X @ Ca.T],
            [Ba.T, -(sol.gamma_2**2) * np.eye(q), np.zeros((q, r))],
            [Ca @ X, np.zeros((r, q)), -np.eye(r)],
        ]
    )
    Y = sol.F @ sol.X2
    Qh, Rh = _sqrt_psd(Q), _sqrt_psd(R)
    m42 = np.block(
        [
            [A @ sol.X2 + sol.X2 @ A.T - B_v @ Y - Y.T @ B_v.T, sol.X2 @ Qh, Y.T @ Rh],
            [Qh @ sol.X2, -np.eye(n), np.zeros((n, l))],
            [Rh @ Y, np.zeros((l, n)), -np.eye(l)],
        ]
    )
    m43 = np.block([[-sol.Z, np.eye(n)], [np.eye(n), -sol.X2]])
    return {"37": m37, "42": m42, "43": m43}


def lqr_cross_check(plant, Q, R):
    """``control.lqr(A, B_v, Q, R)``: the gain K (v = -K x) and the closed-loop eigenvalues."""
    import control  # here: it imports matplotlib.pyplot (~1-2 s), which a flight never needs

    K, S, ev = control.lqr(plant.A, plant.B_v, Q, R)
    return np.asarray(K), np.asarray(S), np.asarray(ev)
