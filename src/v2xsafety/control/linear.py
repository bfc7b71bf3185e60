"""Linearisations of the control laws and the loop the engine runs (docs/model.md section 7).

``v2xsafety stability`` analyses the law the scenario names (``controller.law``) on the
vehicles it names, in two loops:

held loop (the engine's)
    the law sampled every ``T_s = controller.sample_time_s`` on the state at the sample,
    its request held over the period (zero-order hold), each vehicle's acceleration
    following the request through its drive lag, as :mod:`v2xsafety.vehicle.kernels`
    models it about a cruise (eq. (1.8)): the drive torque is a first-order lag
    ``vehicle.powertrain_tau_s`` behind the feed-forward ``M_eff u + F_res(v)``, so with
    ``M_eff a = F_d - F_res(v)`` and ``F_res' = 2 (rho c_d A_f / 2) v*`` about the speed v*

    .. math::

        \\dot a_j = \\frac{u_j - a_j}{\\tau_j} - \\beta_j a_j,\\qquad
        \\beta_j = \\frac{2\\,(\\rho c_d A_f/2)\\, v^*}{M_{eff,j}}            \\quad (L.1)

    (position and speed the integrals of a).  Valid while the request stays within the
    drive path, ``u > -F_res(v*)/M_eff`` (``drive_margin_mps2``, about 0.27 m/s^2 at
    85 km/h); a deeper request brakes through ``brakes.tau_p_s`` instead.  Everything is
    evaluated at ``z = e^{j w T_s}`` for ``0 < w <= pi/T_s`` (Nyquist).
continuous loop (eq. (2)'s model)
    the law in continuous time on ideal actuators (``a_j = u_j``, double integrators), as
    the paper's eq. (2) and the earlier ``stability`` output.  A law that keeps its
    previous request (``obs[i, O_U]``, CACC) is read as the ODE whose one explicit step of
    ``T_s`` the kernel is, ``du/dt = (F(u, obs) - u) / T_s``.

A law enters both through its **linearisation**: the partial derivatives of its request
u_i with respect to the observation columns of every vehicle,
``J[i, j, c] = d u_i / d obs[j, c]`` (shape (N, N, N_OBS), :mod:`v2xsafety.control.laws.base`)
about the cruise, with the time gap of the spacing error the law regulates.  The
built-ins' are closed forms here (:data:`BUILTIN`); a plugin law declares one with
``register_law(..., linearization=...)``: a function ``f(params, ctx, controller, W,
theta)`` of what the law is handed, never the scenario (its own section, the engine context
:class:`~v2xsafety.context.EngineContext` with the analysed string's ``n_vehicles`` and
``sample_time_s``, the engine's settings ``[controller]``, the neighbour matrix and the
trigger), returning J or ``(J, time_gap_s)`` (a matrix function, as python-control's
``linearize`` gives the matrices of a system), or ``"numeric"``: central differences of
its kernel about the cruise state, exact for a law affine in its observations.  A law
without one (``aeb``: staged, latched, not linear) is refused by name.

The observations, in deviations from the cruise (xi_j position, w_j speed, a_j
acceleration, lead j = 0): ``O_X = xi_j``, ``O_V = w_j``, ``O_A = a_j``, ``O_U`` the
previous request, ``O_P = xi_j - xi_0 + h sum_{1<=m<=j} w_m`` and ``O_VE = w_j - w_0``
(eq. (1), h = ``controller.time_headway_s``), ``O_GAP = xi_{j-1} - xi_j``; ``O_LEN``,
``O_T`` and the memory cells are constants (a law that depends on them has no
linearisation).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
import scipy.linalg

from v2xsafety.control.laws.base import (
    N_MEM,
    N_OBS,
    O_A,
    O_GAP,
    O_LEN,
    O_MEM,
    O_P,
    O_T,
    O_U,
    O_V,
    O_VE,
    O_X,
)  # fmt: skip
from v2xsafety.control.params import DeprecatedInterfaceWarning
from v2xsafety.errors import InputError

__all__ = [
    "BUILTIN",
    "LinearLaw",
    "VehicleLag",
    "law_linearization",
    "require_linearization",
    "numeric_jacobian",
    "string_lengths",
    "vehicle_lags",
    "state_feedback",
    "loop_response",
    "Loop",
    "loop_modes",
]


@dataclass(frozen=True)
class LinearLaw:
    """A law's linearisation about the cruise.

    Attributes
    ----------
    name : str
        The law.
    jacobian : ndarray, shape (N, N, N_OBS)
        ``d u_i / d obs[j, c]`` (row 0, the lead, unused).
    time_gap_s : float
        h of the spacing error ``x_{i-1} - x_i - (d + h v_i)`` the law regulates [s]
        (consensus: ``controller.time_headway_s``; acc, cacc: their ``time_gap_s``).
    source : str
        ``"closed form"``, ``"declared"`` or ``"numeric"``.
    """

    name: str
    jacobian: np.ndarray
    time_gap_s: float
    source: str

    @property
    def dynamic(self) -> bool:
        """Whether the law keeps a state: its request depends on the previous ones."""
        return bool(np.any(self.jacobian[1:, :, O_U] != 0.0))


# ------------------------------------------------------------------ built-in closed forms
# Each gets what the engine hands the law (issue 22): its own section ``p``, the engine
# context ``ctx`` (``ctx.n_vehicles`` the analysed string's N), the engine's settings
# ``controller`` ([controller]), the neighbour matrix W and the trigger theta.
def _consensus(p, ctx, controller, W: np.ndarray, theta: float) -> tuple[np.ndarray, float]:
    """Eq. (4): u_i = -c0p p^i - c0v v^i - sum_j W_ij (kp (p^i - p^j) + kv (v^i - v^j)).

    ``p`` is ``[consensus]``; the time gap is the engine's (``controller.time_headway_s``),
    whose errors the law regulates.
    """
    from v2xsafety.control.consensus import Gains

    g = Gains.from_params(p)
    n = int(ctx.n_vehicles)
    kp, kv = g.cp + theta * g.delta_cp, g.cv + theta * g.delta_cv
    J = np.zeros((n, n, N_OBS))
    for i in range(1, n):
        J[i, i, O_P] = -g.cp0
        J[i, i, O_VE] = -g.cv0
        for j in range(n):
            if W[i, j] != 0.0:
                J[i, i, O_P] -= W[i, j] * kp
                J[i, j, O_P] += W[i, j] * kp
                J[i, i, O_VE] -= W[i, j] * kv
                J[i, j, O_VE] += W[i, j] * kv
    return J, float(controller.time_headway_s)


def _acc(p, ctx, controller, W: np.ndarray, theta: float) -> tuple[np.ndarray, float]:
    """(A.1): u_i = ((v_{i-1} - v_i) + lambda (g_i - s_0 - h v_i)) / h (``p``: ``[acc]``)."""
    h, lam = p.time_gap_s, p.gain_per_s
    n = int(ctx.n_vehicles)
    J = np.zeros((n, n, N_OBS))
    for i in range(1, n):
        J[i, i - 1, O_V] = 1.0 / h
        J[i, i, O_V] = -(1.0 + lam * h) / h
        J[i, i, O_GAP] = lam / h
    return J, float(h)


def _cacc(p, ctx, controller, W: np.ndarray, theta: float) -> tuple[np.ndarray, float]:
    """(C.1) sampled: u_i = U_i + T_s (-U_i + k_p e_i + k_d de_i + U_{i-1}) / h with
    e_i = g_i - r - h v_i and de_i = v_{i-1} - v_i - h a_i (U the previous requests;
    ``p``: ``[cacc]``, T_s: ``ctx.sample_time_s``)."""
    h, kp, kd = p.time_gap_s, p.kp_per_s2, p.kd_per_s
    ts = ctx.sample_time_s
    n = int(ctx.n_vehicles)
    J = np.zeros((n, n, N_OBS))
    for i in range(1, n):
        J[i, i, O_U] = 1.0 - ts / h
        J[i, i - 1, O_U] = ts / h
        J[i, i, O_GAP] = ts * kp / h
        J[i, i, O_V] = -ts * (kp * h + kd) / h
        J[i, i - 1, O_V] = ts * kd / h
        J[i, i, O_A] = -ts * kd
    return J, float(h)


#: Closed-form linearisations of the built-in laws, by name (attached here, not in the
#: laws' files; used only for the laws registered by the package itself).
BUILTIN: dict[str, Callable[..., tuple[np.ndarray, float]]] = {
    "consensus": _consensus,
    "acc": _acc,
    "cacc": _cacc,
}


# ------------------------------------------------------------------ numeric linearisation
def _cruise_obs(controller, lengths, time_gap_s: float, v_star: float) -> np.ndarray:
    """Observations of a string cruising at v* with CG gaps d + h v* (h the law's gap).

    Parameters
    ----------
    controller : ControllerParams
        The engine's settings (``standstill_spacing_m`` d [m], ``time_headway_s`` of the
        eq. (1) errors [s]).
    lengths : array_like
        Length of each vehicle of the string [m] (the engine's ``O_LEN`` column; its size
        is the string's N).
    time_gap_s, v_star : float
        The law's time gap [s] and the cruise speed [m/s].
    """
    from v2xsafety.control.spacing import spacing_errors_array

    lengths = np.asarray(lengths, dtype=float).reshape(-1)
    n = lengths.size
    d = controller.standstill_spacing_m
    gap = d + time_gap_s * v_star
    x = -np.arange(n) * gap
    v = np.full(n, v_star)
    obs = np.zeros((n, N_OBS))
    obs[:, O_X], obs[:, O_V], obs[:, O_LEN] = x, v, lengths
    obs[0, O_GAP] = np.inf
    obs[1:, O_GAP] = x[:-1] - x[1:] - 0.5 * (lengths[:-1] + lengths[1:])
    obs[:, O_P], obs[:, O_VE] = spacing_errors_array(x, v, d, controller.time_headway_s)
    return obs


def string_lengths(scenario, n: int) -> np.ndarray:
    """The lengths [m] of an analysed string of ``n`` vehicles: the scenario's, the last
    repeated when ``n`` is longer."""
    from v2xsafety.vehicle.braking import vehicle_lengths

    ls = np.asarray(vehicle_lengths(scenario), dtype=float)
    if ls.size >= n:
        return ls[:n]
    return np.concatenate([ls, np.full(n - ls.size, ls[-1])])


def _is_scenario(obj: Any) -> bool:
    return hasattr(obj, "engine_context") and hasattr(obj, "section_params")


def numeric_jacobian(law, params, ctx, controller, W=None, theta=None, time_gap_s=None,
                     v_star=None, analysis: str = "stability", *, lengths=None,
                     row=None) -> np.ndarray:  # fmt: skip
    """``d u_i / d obs[j, c]`` of a law's kernel by central differences about the cruise.

    The law gets what the engine hands it, never the scenario: its packed row
    ``pack(params, ctx)`` and the observations of the cruising string.  Steps of 1e-3 (in
    the observation's SI unit); exact for a law affine in its observations.  A law that
    reads the time, the lengths or its memory cells, or writes its memory, is refused.

    Parameters
    ----------
    law : ControlLaw
    params : Params or None
        The law's own section.
    ctx : EngineContext
        The engine context; ``ctx.n_vehicles`` is the analysed string's N.
    controller : ControllerParams
        The engine's settings (standstill spacing, time headway of eq. (1)).
    W : ndarray, shape (N, N)
        Neighbour matrix.
    theta : float
        The trigger (1: warned).
    time_gap_s, v_star : float
        The law's time gap [s] and the cruise speed [m/s].
    analysis : str
        Named in the error messages.
    lengths : array_like, shape (N,)
        Vehicle lengths [m] (the ``O_LEN`` column).
    row : ndarray, optional
        The packed row instead of ``pack(params, ctx)`` (a law registered with the old
        ``pack(scenario)``).

    The form before issue 22, ``numeric_jacobian(law, scenario, n, W, theta, time_gap_s,
    v_star, analysis)``, still runs, with a DeprecationWarning.

    Raises
    ------
    InputError
        A non-finite request about the cruise, or a law with memory (naming the law and
        ``analysis``).
    """
    if _is_scenario(params):  # the form before issue 22: (law, scenario, n, W, theta, h, v, a)
        import warnings

        warnings.warn(
            "numeric_jacobian(law, scenario, n, W, theta, time_gap_s, v_star, analysis) is "
            "deprecated (issue 22): give numeric_jacobian(law, params, ctx, controller, W, "
            "theta, time_gap_s, v_star, analysis, lengths=...), what the engine hands the law",
            DeprecatedInterfaceWarning,
            stacklevel=2,
        )
        sc, n = params, int(ctx)
        W, theta, time_gap_s, v_star, analysis = controller, W, theta, time_gap_s, v_star
        return numeric_jacobian(
            law, law.own_params(sc), replace(sc.engine_context(), n_vehicles=n),
            sc.section_params("controller"), W, theta, time_gap_s, v_star,
            "stability" if analysis is None else analysis,
            lengths=string_lengths(sc, n), row=law.row(sc),
        )  # fmt: skip
    if lengths is None or time_gap_s is None or v_star is None:
        raise TypeError("numeric_jacobian needs time_gap_s, v_star and lengths")
    base = _cruise_obs(controller, lengths, time_gap_s, v_star)
    if base.shape[0] != ctx.n_vehicles:
        raise ValueError(f"lengths has {base.shape[0]} entries for {ctx.n_vehicles} vehicles")
    row = law.row_of(params, ctx) if row is None else np.ascontiguousarray(row, dtype=float)
    W = np.ascontiguousarray(W, dtype=float)
    J = np.zeros((ctx.n_vehicles, ctx.n_vehicles, N_OBS))
    for i in range(1, ctx.n_vehicles):
        J[i] = _jacobian_row(law, i, base, W, float(theta), row, analysis)
    J[np.abs(J) < 1e-12] = 0.0
    return J


def _jacobian_row(law, i: int, base: np.ndarray, W: np.ndarray, theta: float,
                  row: np.ndarray, analysis: str) -> np.ndarray:  # fmt: skip
    """``d u_i / d obs[j, c]`` of follower ``i`` (central differences, step 1e-3), after
    checking that the law neither keeps memory nor reads the time or the lengths."""
    n = base.shape[0]
    Ji = np.zeros((n, N_OBS))
    step = 1e-3
    for j in range(n):
        for c in range(N_OBS):
            if j == 0 and c == O_GAP:
                continue  # the lead's gap is inf: no law may use it
            up, dn = base.copy(), base.copy()
            up[j, c] += step
            dn[j, c] -= step
            fu = float(law.kernel(i, up, W, theta, row))
            fd = float(law.kernel(i, dn, W, theta, row))
            if not (np.isfinite(fu) and np.isfinite(fd)):
                raise InputError(
                    f"{analysis}: control law {law.name!r} gives a non-finite request "
                    "about the cruise: it has no numeric linearisation"
                )
            Ji[j, c] = (fu - fd) / (2.0 * step)
    probe = base.copy()
    law.kernel(i, probe, W, theta, row)
    writes = not np.array_equal(probe[:, O_MEM:O_MEM + N_MEM], base[:, O_MEM:O_MEM + N_MEM])
    reads = np.any(np.abs(Ji[:, [O_T, O_LEN]]) > 1e-9) or np.any(np.abs(Ji[:, O_MEM:]) > 1e-9)
    if writes or reads:
        raise InputError(
            f"{analysis}: control law {law.name!r} keeps memory or reads the time or "
            "the lengths: it has no numeric linearisation (declare one with "
            "register_law(..., linearization=f))"
        )
    return Ji


def require_linearization(scenario, analysis: str = "stability") -> None:
    """Refuse, before any work, a law without a linearisation (InputError naming it)."""
    from v2xsafety.control.laws import get_law

    law = get_law(scenario.controller.law)
    if getattr(law, "linearization", None) is None and not (
        law.builtin_code >= 0 and law.name in BUILTIN
    ):
        raise InputError(_no_linearization(law.name, analysis))


def _no_linearization(name: str, analysis: str) -> str:
    return (
        f"{analysis}: control law {name!r} has no linearisation, so it has no "
        "string-stability analysis (a plugin law may declare one: register_law(..., "
        "linearization=f or 'numeric')); choose controller.law = consensus, acc or cacc"
    )


def law_linearization(scenario, n: int, W: np.ndarray, theta: float, v_star: float,
                      analysis: str = "stability") -> LinearLaw:  # fmt: skip
    """The linearisation of the scenario's law (``controller.law``) for N vehicles.

    Raises
    ------
    InputError
        The law declares none (``analysis: control law 'aeb' has no linearisation ...``).
    """
    from v2xsafety.control.laws import get_law

    law = get_law(scenario.controller.law)
    decl = getattr(law, "linearization", None)
    if decl is None and law.builtin_code >= 0:
        decl = BUILTIN.get(law.name)
        source = "closed form"
    else:
        source = "declared"
    if decl is None:
        raise InputError(_no_linearization(law.name, analysis))
    if isinstance(decl, str):
        if decl != "numeric":
            raise InputError(
                f"{analysis}: control law {law.name!r} declares linearization = {decl!r}: "
                "allowed a function or 'numeric'"
            )
        h = float(scenario.controller.time_headway_s)
        ctx = replace(scenario.engine_context(), n_vehicles=int(n))
        J = numeric_jacobian(
            law, law.own_params(scenario), ctx, scenario.section_params("controller"), W,
            theta, h, v_star, analysis, lengths=string_lengths(scenario, n),
            row=law.row(scenario),
        )  # fmt: skip
        return LinearLaw(law.name, J, h, "numeric")
    out = _declared_jacobian(decl, law, scenario, n, W, theta)
    if isinstance(out, tuple):
        J, h = out
    else:
        J, h = out, scenario.controller.time_headway_s
    J = np.asarray(J, dtype=float)
    if J.shape != (n, n, N_OBS) or not np.all(np.isfinite(J)):
        raise InputError(
            f"{analysis}: control law {law.name!r}: its linearisation must be a finite array "
            f"of shape ({n}, {n}, {N_OBS}) (d u_i / d obs[j, c]), got {J.shape}"
        )
    if np.any(J[1:, :, [O_T, O_LEN]] != 0.0) or np.any(J[1:, :, O_MEM:] != 0.0):
        raise InputError(
            f"{analysis}: control law {law.name!r}: its linearisation depends on the time, "
            "the lengths or its memory cells, which have no deviation about a cruise"
        )
    return LinearLaw(law.name, J, float(h), source)


def _declared_jacobian(decl, law, scenario, n: int, W: np.ndarray, theta: float):
    """Call a law's linearisation with what the engine hands the law, not the scenario.

    ``decl(params, ctx, controller, W, theta)``: the law's own section, the engine context
    with ``n_vehicles = n`` (the analysed string, which ``stability --vehicles`` may make
    longer than the scenario's), ``[controller]``, W and theta.  A declared
    ``decl(scenario, n_vehicles, W, theta)`` (four arguments, before issue 22; its
    registration warned) gets the scenario.
    """
    from v2xsafety.control.laws.base import positional_arity

    if positional_arity(decl) == 4:
        return decl(scenario, n, W, theta)
    ctx = replace(scenario.engine_context(), n_vehicles=int(n))
    return decl(law.own_params(scenario), ctx, scenario.section_params("controller"), W, theta)


# ------------------------------------------------------------------ vehicles
@dataclass(frozen=True)
class VehicleLag:
    """The drive-path parameters of (L.1), one entry per vehicle (lead first).

    Attributes
    ----------
    tau_s : ndarray
        Drive lag tau_j = ``vehicle.powertrain_tau_s`` [s].
    beta_per_s : ndarray
        beta_j of (L.1) [1/s].
    drive_margin_mps2 : ndarray
        F_res(v*) / M_eff [m/s^2]: the deceleration request below which the vehicle
        brakes (the linear drive-path model then no longer holds).
    speed_mps : float
        The cruise speed v* [m/s] (the lead's initial speed).
    """

    tau_s: np.ndarray
    beta_per_s: np.ndarray
    drive_margin_mps2: np.ndarray
    speed_mps: float


def vehicle_lags(scenario, n: int, analysis: str = "stability") -> VehicleLag:
    """(L.1)'s parameters of the scenario's vehicles, about the lead's initial speed.

    A platoon of n vehicles: the scenario's own when it has n; more or fewer only when
    the scenario's vehicles are alike (then every vehicle is vehicle 0's); else an
    InputError naming ``--vehicles``.
    """
    from v2xsafety.constants import KPH, G
    from v2xsafety.vehicle import kernels as vk
    from v2xsafety.vehicle.braking import pack_platoon_vehicles

    v_star = float(scenario.platoon.initial_speeds_kph[0]) * KPH
    if not v_star > 0.0:
        raise InputError(
            f"{analysis}: platoon.initial_speeds_kph[0] = "
            f"{scenario.platoon.initial_speeds_kph[0]!r} is out of range: the analysis "
            "linearises about the lead's cruising speed, allowed > 0 km/h"
        )
    vp, vrow = pack_platoon_vehicles(scenario)
    n_sc = vrow.size
    if n != n_sc:
        if np.unique(vrow).size > 1:
            raise InputError(
                f"--vehicles = {n} is out of range for {analysis}: the scenario's "
                f"{n_sc} vehicles differ (per-vehicle lists), so allowed only {n_sc}"
            )
        vrow = np.zeros(n, dtype=np.int64)
    rows = vp[vrow]
    tau = 1.0 / rows[:, vk.P_INV_TAU_D]
    meff = rows[:, vk.P_MEFF]
    f_res = rows[:, vk.P_DRAG] * v_star**2 + rows[:, vk.P_ROLL] * rows[:, vk.P_MASS] * G
    beta = 2.0 * rows[:, vk.P_DRAG] * v_star / meff
    return VehicleLag(tau, beta, f_res / meff, v_star)


# ------------------------------------------------------------------ the loops
def _obs_map(n: int, h_ctrl: float) -> dict[int, np.ndarray]:
    """Observation columns as linear maps of the state [xi (n), w (n), a (n)]."""
    eye = np.eye(n)
    z = np.zeros((n, n))
    C: dict[int, np.ndarray] = {}
    C[O_X] = np.hstack([eye, z, z])
    C[O_V] = np.hstack([z, eye, z])
    C[O_A] = np.hstack([z, z, eye])
    lead = np.zeros((n, n))
    lead[:, 0] = 1.0
    T = np.tril(np.ones((n, n)))
    T[:, 0] = 0.0
    C[O_P] = np.hstack([eye - lead, h_ctrl * T, z])
    C[O_VE] = np.hstack([z, eye - lead, z])
    gap = np.zeros((n, n))
    for j in range(1, n):
        gap[j, j - 1], gap[j, j] = 1.0, -1.0
    C[O_GAP] = np.hstack([gap, z, z])
    return C


def state_feedback(lin: LinearLaw, h_ctrl: float) -> tuple[np.ndarray, np.ndarray]:
    """The law as ``u = Kx [xi; w; a] + Ku U_prev`` (rows 1..N-1; row 0 zero).

    Parameters
    ----------
    lin : LinearLaw
    h_ctrl : float
        ``controller.time_headway_s`` [s], in the engine's spacing errors O_P.

    Returns
    -------
    Kx : ndarray, shape (N, 3N)
    Ku : ndarray, shape (N, N)
    """
    J = lin.jacobian
    n = J.shape[0]
    Kx = np.zeros((n, 3 * n))
    for c, C in _obs_map(n, h_ctrl).items():
        Kx += J[:, :, c] @ C
    Ku = J[:, :, O_U].copy()
    Kx[0] = 0.0
    Ku[0] = 0.0
    return Kx, Ku


def _vehicle_zoh(tau: float, beta: float, ts: float) -> tuple[np.ndarray, np.ndarray]:
    """ZOH of (L.1) on (xi, w, a) with input u held over ts (Van Loan)."""
    A = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [0.0, 0.0, -(1.0 / tau + beta)]])
    M = np.zeros((4, 4))
    M[:3, :3] = A
    M[2, 3] = 1.0 / tau
    E = scipy.linalg.expm(M * ts)
    return E[:3, :3], E[:3, 3]


def _vehicle_response(veh: VehicleLag, zs: np.ndarray, loop: str, ts: float) -> np.ndarray:
    """Per vehicle and frequency, (xi, w, a) per unit request: shape (F, N, 3)."""
    n = veh.tau_s.size
    out = np.empty((zs.size, n, 3), dtype=complex)
    if loop == "continuous":  # ideal actuator: a = u, zs = s
        s = zs[:, None]
        out[:, :, 0] = 1.0 / (s * s)
        out[:, :, 1] = 1.0 / s
        out[:, :, 2] = 1.0
        return out
    done: dict[tuple[float, float], np.ndarray] = {}
    eye = np.eye(3)
    for j in range(n):
        key = (float(veh.tau_s[j]), float(veh.beta_per_s[j]))
        if key not in done:
            Ad, bd = _vehicle_zoh(key[0], key[1], ts)
            lhs = zs[:, None, None] * eye - Ad  # (zI - Ad)^{-1} bd
            rhs = np.broadcast_to(bd.astype(complex), (zs.size, 3))[..., None]
            done[key] = np.linalg.solve(lhs, rhs)[..., 0]
        out[:, j] = done[key]
    return out


class Loop:
    """One loop (held or continuous) of a linearised law on its vehicles, ready to evaluate.

    Parameters
    ----------
    lin : LinearLaw
    veh : VehicleLag
    h_ctrl : float
        ``controller.time_headway_s`` [s] (the engine's O_P).
    loop : {"held", "continuous"}
    ts : float
        ``controller.sample_time_s`` [s].
    """

    def __init__(self, lin: LinearLaw, veh: VehicleLag, h_ctrl: float, loop: str, ts: float):
        if loop not in ("held", "continuous"):
            raise InputError(f"loop = {loop!r} is not allowed: choose held or continuous")
        self.lin, self.veh, self.loop, self.ts = lin, veh, loop, float(ts)
        self.Kx, self.Ku = state_feedback(lin, h_ctrl)

    def response(self, omega_rad_s: np.ndarray) -> dict[str, np.ndarray]:
        """Responses to the lead's request at the frequencies ``omega_rad_s`` > 0 [rad/s].

        Returns
        -------
        dict
            ``"e"`` (F, N-1): spacing errors ``xi_{i-1} - xi_i - h w_i`` (h the law's
            time gap) per unit of the lead's acceleration a_0 [s^2]; ``"a"`` (F, N):
            accelerations per unit of a_0 (column 0 = 1); ``"scale"`` (F,): the lead's
            position per unit of a_0 [s^2] (the scale of the round-off in ``"e"``).
        """
        w = np.atleast_1d(np.asarray(omega_rad_s, dtype=float))
        n = self.Ku.shape[0]
        chunk = max(1, 2_000_000 // (n * n))  # frequencies per batched solve (~32 MB)
        parts = [self._response(w[k:k + chunk]) for k in range(0, w.size, chunk)]
        return {key: np.concatenate([p[key] for p in parts]) for key in ("e", "a", "scale")}

    def _response(self, w: np.ndarray) -> dict[str, np.ndarray]:
        Kx, Ku, ts = self.Kx, self.Ku, self.ts
        n = Ku.shape[0]
        if self.loop == "held":
            zs = np.exp(1j * w * ts)
        else:
            zs = 1j * w
        P = _vehicle_response(self.veh, zs, self.loop, ts)  # (F, N, 3)
        M = (Kx[None, :, 0:n] * P[:, None, :, 0] + Kx[None, :, n:2 * n] * P[:, None, :, 1]
             + Kx[None, :, 2 * n:] * P[:, None, :, 2])  # fmt: skip
        eye = np.eye(n)
        if self.loop == "continuous" and self.lin.dynamic:
            # du/dt = (F(u, obs) - u) / T_s: (1 + s T_s) u = Ku u + M u
            lhs = (1.0 + zs[:, None, None] * ts) * eye - Ku[None] - M
            lhs[:, 0, :] = 0.0
            lhs[:, 0, 0] = 1.0
        elif self.loop == "continuous":
            lhs = eye[None] - M - Ku[None]
        else:  # U_prev = z^{-1} u
            lhs = eye[None] - M - (1.0 / zs)[:, None, None] * Ku[None]
        rhs = np.zeros((w.size, n, 1), dtype=complex)
        rhs[:, 0, 0] = 1.0
        u = np.linalg.solve(lhs, rhs)[..., 0]  # (F, N) per unit lead request
        xi = P[:, :, 0] * u
        ww = P[:, :, 1] * u
        a = P[:, :, 2] * u
        a0 = a[:, 0:1]
        e = (xi[:, :-1] - xi[:, 1:] - self.lin.time_gap_s * ww[:, 1:]) / a0
        return {"e": e, "a": a / a0, "scale": np.abs(xi[:, 0] / a0[:, 0])}


def loop_response(lin: LinearLaw, veh: VehicleLag, h_ctrl: float, omega_rad_s: np.ndarray,
                  loop: str, ts: float) -> dict[str, np.ndarray]:  # fmt: skip
    """:meth:`Loop.response` of a one-off :class:`Loop` (see there)."""
    return Loop(lin, veh, h_ctrl, loop, ts).response(omega_rad_s)


def _block_eigvals(M: np.ndarray, n_f: int, per: int) -> np.ndarray:
    """Eigenvalues of a matrix over ``per`` state kinds x ``n_f`` vehicles (kind-major);
    blockwise when it is block lower triangular in vehicle order (predecessor graphs)."""
    perm = np.ravel(np.column_stack([np.arange(n_f) + k * n_f for k in range(per)]))
    P = M[np.ix_(perm, perm)]
    upper = np.triu(np.ones((n_f, n_f), dtype=bool), 1)
    mask = np.kron(upper, np.ones((per, per), dtype=bool))
    if not np.any(P[mask] != 0.0):
        return np.concatenate([
            np.linalg.eigvals(P[per * i:per * i + per, per * i:per * i + per]) for i in range(n_f)
        ])  # fmt: skip
    return np.linalg.eigvals(M)


def loop_modes(lin: LinearLaw, veh: VehicleLag, h_ctrl: float, ts: float) -> dict[str, float]:
    """Stability of the followers' loops (the lead's own states excluded).

    Returns
    -------
    dict
        ``held_spectral_radius``: of the held loop (ZOH at T_s, drive lag (L.1), the
        previous requests as states; < 1: stable); ``max_real_eig_per_s`` and
        ``min_damping_ratio`` of the continuous loop on ideal actuators.
    """
    n = lin.jacobian.shape[0]
    Kx, Ku = state_feedback(lin, h_ctrl)
    f = np.arange(1, n)
    m = n - 1
    # held: state [xi, w, a, U_prev] of the followers
    Ad = np.zeros((3 * n, 3 * n))
    Bd = np.zeros((3 * n, n))
    for j in range(n):
        A1, b1 = _vehicle_zoh(float(veh.tau_s[j]), float(veh.beta_per_s[j]), ts)
        idx = [j, n + j, 2 * n + j]
        Ad[np.ix_(idx, idx)] = A1
        Bd[idx, j] = b1
    sx = np.concatenate([f, n + f, 2 * n + f])
    Kxf = Kx[np.ix_(f, sx)]
    Kuf = Ku[np.ix_(f, f)]
    Adf = Ad[np.ix_(sx, sx)]
    Bdf = Bd[np.ix_(sx, f)]
    Phi = np.block([[Adf + Bdf @ Kxf, Bdf @ Kuf], [Kxf, Kuf]])
    rho = float(np.max(np.abs(_block_eigvals(Phi, m, 4))))
    # continuous, ideal actuator: state [xi, w] (+ u for a dynamic law); a = u
    Kp, Kv, Ka = Kxf[:, :m], Kxf[:, m:2 * m], Kxf[:, 2 * m:]
    z, eye = np.zeros((m, m)), np.eye(m)
    if lin.dynamic:
        A = np.block([[z, eye, z], [z, z, eye],
                      [Kp / ts, Kv / ts, (Kuf + Ka - eye) / ts]])  # fmt: skip
        lam = _block_eigvals(A, m, 3)
    else:
        G = np.linalg.solve(eye - Ka, np.hstack([Kp, Kv]))
        A = np.block([[z, eye], [G[:, :m], G[:, m:]]])
        lam = _block_eigvals(A, m, 2)
    mag = np.abs(lam)
    zeta = np.where(mag > 0, -lam.real / np.where(mag > 0, mag, 1.0), 1.0)
    return {
        "held_spectral_radius": rho,
        "max_real_eig_per_s": float(lam.real.max()),
        "min_damping_ratio": float(zeta.min()),
    }


def describe(lin: LinearLaw) -> dict[str, Any]:
    """What the report says about the linearisation."""
    return {"law": lin.name, "linearization": lin.source, "time_gap_s": lin.time_gap_s}
