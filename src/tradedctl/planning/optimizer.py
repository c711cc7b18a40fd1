"""KOMO-like path optimisation as a sequence of OSQP QPs (an SQP).

Decision variables: the joint path x = (q_1 ... q_T) of one arm (q_0 is the
start state, fixed). The problem (as KOMO's k-order Markov form, kOrder 2):

    min   w_acc * sum_t |q_{t+1} - 2 q_t + q_{t-1}|^2  + w_rest * sum_t |q_t - q_rest|^2
    s.t.  lower <= q_t <= upper                          (joint limits)
          TCP(q_t) = G_t        for the goal steps        (6-D pose equalities)
          d_ij(q_c) >= margin   for every body i, obstacle j and check
                                configuration c (waypoints and segment midpoints)

with q_{-1} = q_0 and q_{T+1} = q_T (start and end at rest). Each SQP
iteration linearises the pose errors (geometric Jacobian) and the signed
distances (python-fcl witness points and normals, ``collision.py``) at the
current path and solves one QP with OSQP:

    min_dx  cost(x + dx) + mu * (sum s + sum |r|)    (l1 penalties, TrajOpt-style)
    s.t.    d + g^T dx + s >= margin, s >= 0
            J dx - r = e
            box: joint limits and the trust region |dx|_inf <= rho

The step is accepted by the ratio of true to predicted merit decrease
(trust region grows x1.5 / shrinks x0.4); mu grows x10 while the
constraints are violated at convergence. OSQP is warm-started from the
previous solution. Success: every goal error below ``goal_tol`` (1 mm,
0.01 rad) and every checked distance >= margin - ``dist_tol``; anything
else is a failure with the reason.

Why our own SQP rather than a library: the issue asks for exactly this
structure (KOMO's formulation solved as OSQP QPs with fcl distances);
no maintained Python package provides it for a custom fcl model.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
import osqp
import scipy.sparse as sp

from tradedctl.planning.collision import CollisionModel
from tradedctl.planning.kinematics import pose_errors


@dataclass
class SQPOptions:
    w_acc: float = 1.0
    w_rest: float = 1e-3
    margin: float = 0.02
    active: float = 0.04          # pairs within margin + this are linearised
    dist_tol: float = 0.002
    goal_tol_pos: float = 1e-3
    goal_tol_rot: float = 1e-2
    mu0: float = 30.0
    mu_max: float = 3e4
    rho0: float = 0.3
    rho_min: float = 1e-3
    rho_max: float = 1.0
    max_iters: int = 25
    limit_pad: float = 1e-3
    time_limit: float = 2.0
    qp_eps: float = 1e-3
    min_iters: int = 2
    slack_reg: float = 10.0
    qp_max_iter: int = 200


@dataclass
class Goal:
    step: int                     # 1..T
    T: np.ndarray                 # 4x4 TCP pose


@dataclass
class SQPResult:
    success: bool
    message: str
    path: np.ndarray              # (T+1, 7) including q_0
    iterations: int
    min_distance: float
    goal_error: float
    time: float
    history: list = field(default_factory=list)


def _accel_matrix(T: int) -> sp.csr_matrix:
    """D (T+1, T+1) over Q = (q_0..q_T) with rest padding at both ends."""
    rows = []
    n = T + 1
    D = sp.lil_matrix((n, n))
    for t in range(n):
        for k, c in ((t - 1, 1.0), (t, -2.0), (t + 1, 1.0)):
            k = min(max(k, 0), n - 1)
            D[t, k] += c
    return D.tocsr()


class PathOptimizer:
    """SQP over a discretised joint path, with a given collision model."""

    def __init__(self, model: CollisionModel, options: SQPOptions | None = None):
        self.model = model
        self.kin = model.kin
        self.opt = options or SQPOptions()

    # --- cost ---------------------------------------------------------
    def _cost_terms(self, T, q0, q_rest):
        D = _accel_matrix(T)
        Dx = D[:, 1:]
        d0 = np.asarray(D[:, 0].todense()).ravel()
        I7 = sp.identity(7, format="csr")
        A = sp.kron(Dx, I7, format="csc")          # acc = A x + b
        b = np.kron(d0, q0)
        o = self.opt
        H = 2 * o.w_acc * (A.T @ A) + 2 * o.w_rest * sp.identity(7 * T, format="csc")
        c = 2 * o.w_acc * (A.T @ b) - 2 * o.w_rest * np.tile(q_rest, T)
        const = o.w_acc * b @ b + o.w_rest * T * q_rest @ q_rest
        return sp.csc_matrix(H), c, const

    # --- evaluation ---------------------------------------------------
    def _checks(self, q0, X):
        """Check configurations: waypoints 1..T and segment midpoints."""
        Q = np.vstack([q0, X])
        mids = 0.5 * (Q[:-1] + Q[1:])
        return np.vstack([X, mids])

    def _evaluate(self, q0, X, goals, skip_fn, active):
        T = X.shape[0]
        C = self._checks(q0, X)
        skip = (lambda n, b, o: skip_fn(self._check_step(n, T), b, o)) if skip_fn else None
        contacts, F, _ = self.model.distances(C, active, skip)
        # goal errors
        if goals:
            steps = np.array([g.step for g in goals])
            Tg = np.array([g.T for g in goals])
            Tc, J = self.kin.tcp_jacobian(X[steps - 1])
            E = pose_errors(Tg, Tc)
        else:
            steps, E, J = np.zeros(0, int), np.zeros((0, 6)), np.zeros((0, 6, 7))
        return contacts, F, steps, E, J

    @staticmethod
    def _check_step(n, T):
        """Check index -> (waypoint step, is_mid): waypoints n < T are step n+1;
        midpoint n - T lies between steps n - T and n - T + 1 (reported as the later)."""
        return (n + 1, False) if n < T else (n - T + 1, True)

    def _merit_parts(self, contacts, E, margin=None):
        m = self._margins(contacts)
        viol_c = np.maximum(0.0, m - contacts.distance).sum() if len(contacts.distance) else 0.0
        viol_g = np.abs(E).sum()
        return viol_c, viol_g

    # --- main ---------------------------------------------------------
    def solve(self, q0, X_init, goals, q_rest=None, skip_fn=None, margin_fn=None,
              step_margin_fn=None) -> SQPResult:
        """Optimise the path from ``q0`` with initial waypoints ``X_init`` (T, 7).

        ``goals``: list of ``Goal`` (6-D TCP pose at a step). ``skip_fn((step,
        is_mid), body, obstacle) -> bool`` drops collision pairs (e.g. the
        fingers against the target during the approach). ``margin_fn(body,
        obstacle) -> metres`` overrides the margin per pair; ``step_margin_fn((step,
        is_mid), body, obstacle, margin) -> metres`` then adjusts it per waypoint
        (e.g. a margin that grows over the lift out of a low grasp).
        """
        t_start = time.perf_counter()
        o = self.opt
        q0 = np.asarray(q0, dtype=float)
        X = self.kin.clip(np.array(X_init, dtype=float))
        T = X.shape[0]
        n = 7 * T
        q_rest = q0 if q_rest is None else np.asarray(q_rest, dtype=float)
        H, c, const = self._cost_terms(T, q0, q_rest)
        lo = np.tile(self.kin.lower + o.limit_pad, T)
        hi = np.tile(self.kin.upper - o.limit_pad, T)
        active = o.margin + o.active

        def margins(cn):
            if margin_fn is None or len(cn.distance) == 0:
                m = np.full(len(cn.distance), o.margin)
            else:
                m = np.array([margin_fn(int(b), int(ob)) for b, ob in zip(cn.body, cn.obstacle)])
            if step_margin_fn is not None and len(m):
                m = np.array([step_margin_fn(self._check_step(int(n), T), int(b), int(ob), float(mk))
                              for n, b, ob, mk in zip(cn.config, cn.body, cn.obstacle, m)])
            return m

        self._margins = margins

        def cost(x):
            return 0.5 * x @ (H @ x) + c @ x + const

        mu, rho = o.mu0, o.rho0
        x = X.ravel()
        contacts, F, steps, E, J = self._evaluate(q0, X, goals, skip_fn, active)
        vc, vg = self._merit_parts(contacts, E)
        merit = cost(x) + mu * (vc + vg)
        history = []
        it = 0
        warm = None
        message = "iteration limit"
        while it < o.max_iters:
            it += 1
            if time.perf_counter() - t_start > o.time_limit:
                message = "time limit"
                break
            G = self.model.gradients(contacts, F)         # (K, 7) per check config
            K = len(contacts.distance)
            # map check configurations to variables (midpoints split half/half)
            cfgs = contacts.config
            is_mid = cfgs >= T
            step = np.where(is_mid, cfgs - T + 1, cfgs + 1)
            w1 = np.where(is_mid, 0.5, 1.0)
            has2 = is_mid & (step > 1)
            kk = np.arange(K)
            blk_k = np.concatenate([kk, kk[has2]])
            blk_s = np.concatenate([step, step[has2] - 1])
            blk_w = np.concatenate([w1, np.full(int(has2.sum()), 0.5)])
            rows_c = np.repeat(blk_k, 7)
            cols_c = (7 * (blk_s - 1))[:, None] + np.arange(7)[None]
            vals_c = (blk_w[:, None] * G[blk_k]).ravel()
            Gc = sp.csc_matrix((vals_c, (rows_c, cols_c.ravel())), shape=(K, n))
            ng = len(steps)
            rows_g = np.repeat(np.arange(6 * ng), 7)
            cols_g = np.repeat(7 * (np.asarray(steps) - 1), 6)[:, None] + np.arange(7)[None]
            vals_g = J.reshape(-1)
            Jg = sp.csc_matrix((vals_g, (rows_g, cols_g.ravel())), shape=(6 * ng, n))
            eg = E.reshape(-1)
            m_g = 6 * ng
            # variables z = [dx (n), s (K), rp (m_g), rn (m_g)]
            nz = n + K + 2 * m_g
            # a small quadratic on the slacks (l1 + l2 penalty) keeps OSQP's ADMM from crawling
            # on the otherwise linear (LP-like) slack block
            Pq = sp.block_diag([H, o.slack_reg * mu * sp.identity(K + 2 * m_g)], format="csc")
            qv = np.concatenate([H @ x + c, mu * np.ones(K + 2 * m_g)])
            I_K, I_g = sp.identity(K, format="csc"), sp.identity(m_g, format="csc")
            A_rows = [
                sp.hstack([sp.identity(n), sp.csc_matrix((n, K + 2 * m_g))]),          # box
                sp.hstack([Gc, I_K, sp.csc_matrix((K, 2 * m_g))]),                     # collision
                sp.hstack([sp.csc_matrix((K, n)), I_K, sp.csc_matrix((K, 2 * m_g))]),  # s >= 0
                sp.hstack([Jg, sp.csc_matrix((m_g, K)), -I_g, I_g]),                    # goal
                sp.hstack([sp.csc_matrix((2 * m_g, n + K)), sp.identity(2 * m_g)]),    # r >= 0
            ]
            A = sp.vstack(A_rows, format="csc")
            l = np.concatenate([np.maximum(lo - x, -rho), margins(contacts) - contacts.distance, np.zeros(K),
                                eg, np.zeros(2 * m_g)])
            u = np.concatenate([np.minimum(hi - x, rho), np.full(K, np.inf), np.full(K, np.inf),
                                eg, np.full(2 * m_g, np.inf)])
            l = np.minimum(l, u)
            solver = osqp.OSQP()
            solver.setup(Pq, qv, A, l, u, verbose=False, eps_abs=o.qp_eps, eps_rel=o.qp_eps,
                         max_iter=o.qp_max_iter, polishing=False, warm_starting=True)
            if warm is not None and len(warm) == nz:
                solver.warm_start(x=warm)
            res = solver.solve()
            z = res.x
            if z is None or not np.all(np.isfinite(z)):
                rho *= 0.4
                if rho < o.rho_min:
                    message = f"QP failed ({res.info.status})"
                    break
                continue
            dx = z[:n]
            s = z[n:n + K]
            r = z[n + K:]
            model_merit = cost(x + dx) + mu * (s.sum() + r.sum())
            pred = merit - model_merit
            x_new = x + dx
            c_new, F_new, steps_n, E_new, J_new = self._evaluate(q0, x_new.reshape(T, 7), goals,
                                                                 skip_fn, active)
            vc_n, vg_n = self._merit_parts(c_new, E_new)
            merit_new = cost(x_new) + mu * (vc_n + vg_n)
            actual = merit - merit_new
            ratio = actual / pred if pred > 1e-12 else (1.0 if actual >= 0 else -1.0)
            history.append(dict(it=it, merit=merit, new=merit_new, ratio=ratio, rho=rho, mu=mu,
                                viol_c=vc_n, viol_g=vg_n, K=K))
            if ratio > 0.1 or (pred <= 1e-12 and actual >= 0):
                x, contacts, F, steps, E, J = x_new, c_new, F_new, steps_n, E_new, J_new
                merit, vc, vg = merit_new, vc_n, vg_n
                warm = z
                if ratio > 0.75:
                    rho = min(rho * 1.5, o.rho_max)
                feasible = self._feasible(contacts, E)
                small = abs(actual) < 1e-4 * max(1.0, abs(merit)) or np.abs(dx).max() < 1e-4
                if feasible and (small or it >= self.opt.min_iters):
                    message = "converged"
                    break
                if small and not feasible:
                    if mu >= o.mu_max:
                        message = "constraints cannot be met (penalty at maximum)"
                        break
                    mu = min(mu * 10, o.mu_max)
                    merit = cost(x) + mu * (vc + vg)
            else:
                rho *= 0.4
                if rho < o.rho_min:
                    if self._feasible(contacts, E):
                        message = "converged"
                    else:
                        if mu < o.mu_max:
                            mu = min(mu * 10, o.mu_max)
                            merit = cost(x) + mu * (vc + vg)
                            rho = o.rho0
                            continue
                        message = "trust region collapsed with constraints violated"
                    break
        Xf = x.reshape(T, 7)
        feasible = self._feasible(contacts, E)
        dmin = float(contacts.distance.min()) if len(contacts.distance) else float("inf")
        gerr = float(np.abs(E[:, :3]).max()) if len(E) else 0.0
        if feasible:
            msg = f"{message}: feasible after {it} iterations"
        else:
            parts = []
            if len(contacts.distance):
                m = self._margins(contacts)
                bad = contacts.distance < m - o.dist_tol
                if bad.any():
                    k = int(np.argmin(contacts.distance - m))
                    parts.append(f"{self.model.bodies[contacts.body[k]].link} within "
                                 f"{contacts.distance[k] * 100:.1f} cm of "
                                 f"{self.model.obstacles[contacts.obstacle[k]].name} "
                                 f"(margin {m[k] * 100:.1f} cm)")
            if len(E):
                pe = np.linalg.norm(E[:, :3], axis=1).max()
                re = np.linalg.norm(E[:, 3:], axis=1).max()
                if pe > o.goal_tol_pos or re > o.goal_tol_rot:
                    parts.append(f"goal error {pe * 1000:.1f} mm / {np.rad2deg(re):.1f} deg")
            msg = f"{message}: " + ("; ".join(parts) or "infeasible")
        return SQPResult(feasible, msg, np.vstack([q0, Xf]), it, dmin, gerr,
                         time.perf_counter() - t_start, history)

    def _feasible(self, contacts, E) -> bool:
        o = self.opt
        ok_c = (len(contacts.distance) == 0) or bool(
            (contacts.distance >= self._margins(contacts) - o.dist_tol).all())
        if len(E):
            ok_g = (np.linalg.norm(E[:, :3], axis=1).max() <= o.goal_tol_pos
                    and np.linalg.norm(E[:, 3:], axis=1).max() <= o.goal_tol_rot)
        else:
            ok_g = True
        return bool(ok_c and ok_g)
