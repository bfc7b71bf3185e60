"""Second-order consensus control of a vehicular network (paper Sec. 2, eqs. (1), (2), (4)).

Notation (paper Sec. 2.1): for vehicle i, ``p^i`` and ``v^i`` are the position and
speed errors against its desired trajectory; the control input is

.. math::

    u^i = -\\sum_{j \\in N_i} (\\bar c^p_{ij} + \\theta^i \\Delta c^p_i)(p^i - p^j)
          -\\sum_{j \\in N_i} (\\bar c^v_{ij} + \\theta^i \\Delta c^v_i)(v^i - v^j)
          - c_0^p p^i - c_0^v v^i                                   \\quad (1), (4)

Stacked over the network, :math:`u = -[c_0^p I + L_{c^p},\\; c_0^v I + L_{c^v}]\\,x`
(eq. (5), ``controller_disc_overall``) and the closed loop is
:math:`\\dot x = \\bar A x + \\bar B \\varrho` (eq. (2)), discretised with a zero-order
hold: :math:`A = e^{\\bar A T_s}`, :math:`B = \\int_0^{T_s} e^{\\bar A \\tau} d\\tau\\, \\bar B`.

The weighted Laplacians are row-wise: vehicle i's row carries the gains of
*its* edges, so with the add-on the Laplacian of vehicle i is scaled by its own
trigger :math:`\\theta^i` (eq. (4): the add-on is :math:`\\Delta c_i`, indexed by the
receiving vehicle).
"""

from __future__ import annotations

import functools
import warnings
from dataclasses import dataclass

import numpy as np
import scipy.linalg

from v2xsafety.constants import G
from v2xsafety.control.params import (
    ConsensusParams,
    ControllerParams,
    DeprecatedInterfaceWarning,
)
from v2xsafety.errors import InputError

__all__ = [
    "G",
    "Gains",
    "adjacency",
    "weighted_laplacian",
    "ClosedLoop",
    "closed_loop",
    "closed_loop_matrices",
    "zoh_discretize",
    "check_stability",
    "sampled_loop_matrix",
    "held_input_loop",
    "block_eigvals",
    "StabilityWarning",
    "require_stable",
    "consensus_input",
]



@dataclass(frozen=True)
class Gains:
    """Controller gains in SI units (position gains in 1/s^2, velocity gains in 1/s).

    Built from the ``[consensus]`` section (:class:`ConsensusParams`) with
    :meth:`from_params`, which applies ``gain_unit`` ("g": the paper's numbers are per g
    and multiplied by 9.81).
    """

    cp: float
    cv: float
    cp0: float
    cv0: float
    delta_cp: float
    delta_cv: float

    @classmethod
    def from_params(cls, p: ConsensusParams) -> Gains:
        """The SI gains of ``[consensus]`` (:meth:`ConsensusParams.si_gains`).

        A :class:`ControllerParams` (the section that held the gains before issue 22)
        gives the gains it stands for, with a DeprecationWarning.
        """
        return cls(*p.si_gains())


def adjacency(n: int, topology: str) -> np.ndarray:
    """Unweighted neighbour matrix ``W[i, j] = 1`` if j is in N_i (vehicle 0 is the lead).

    Parameters
    ----------
    n : int
        Number of vehicles N, the lead included.
    topology : {"predecessor", "bidirectional", "leader_predecessor"}
        predecessor: N_i = {i-1}; bidirectional: N_i = {i-1, i+1};
        leader_predecessor: N_i = {i-1, 0}.  The lead (row 0) has no neighbours in
        the predecessor topologies.
    """
    if n < 1:
        raise InputError(f"number of vehicles = {n} is out of range: allowed >= 1")
    W = np.zeros((n, n))
    for i in range(1, n):
        W[i, i - 1] = 1.0
        if topology == "bidirectional":
            W[i - 1, i] = 1.0
        elif topology == "leader_predecessor":
            W[i, 0] = 1.0
        elif topology != "predecessor":
            raise InputError(
                f"controller.topology = {topology!r} is not allowed: "
                "choose one of predecessor, bidirectional, leader_predecessor"
            )
    return W


def weighted_laplacian(W: np.ndarray, row_gain: np.ndarray) -> np.ndarray:
    """Laplacian ``L = diag(W g) - diag(g) W`` with row i weighted by ``row_gain[i]``.

    ``(L x)_i = sum_j g_i W_ij (x_i - x_j)``: the consensus sum of eq. (1) with
    edge weights :math:`\\bar c_{ij} = g_i W_{ij}`.
    """
    Wg = W * np.asarray(row_gain, dtype=float)[:, None]
    return np.diag(Wg.sum(axis=1)) - Wg


@dataclass(frozen=True)
class ClosedLoop:
    """Linear closed loop of eq. (4)/(5) on a double-integrator string, with the headway.

    Built by :func:`closed_loop` (the one place that assembles these matrices).  The
    state is ``x = [xi; w]`` over the kept vehicles (:attr:`vehicles`): the deviations
    of position [m] and speed [m/s] from the desired trajectory of constant spacing
    (the trajectory at spacing d behind the lead).  The spacing errors of eq. (1) with
    the time headway h are then ``p = xi + h T w``, ``v = w``
    (:func:`v2xsafety.control.spacing.spacing_errors`), so the input of eq. (5),
    ``u = -Kp p - Kv v``, is the state feedback ``u = -K x`` with
    ``K = [Kp, Kv + h Kp T]``.  For h = 0, ``xi = p`` and ``Abar`` is eq. (2)'s.

    Attributes
    ----------
    vehicles : ndarray of int, shape (m,)
        Vehicle indices of the states (0 the lead; 1..N-1 with the lead exogenous).
    time_headway_s : float
        h [s].
    Kp, Kv : ndarray, shape (m, m)
        ``c_0^p I + L_{c^p}`` [1/s^2] and ``c_0^v I + L_{c^v}`` [1/s] of eq. (5),
        rows and columns of the kept vehicles (no headway term).
    T : ndarray, shape (m, m)
        Headway sum: ``(T w)_i = sum_{1 <= j <= i} w_j`` (the lead's speed is not in it).
    K : ndarray, shape (m, 2m)
        State feedback ``[Kp, Kv + h Kp T]``: ``u = -K x``.
    Abar, Bbar : ndarray, shape (2m, 2m) and (2m, m)
        Continuous loop ``x' = Abar x + Bbar rho`` (eq. (2)):
        ``Abar = [[0, I], [-Kp, -(Kv + h Kp T)]]``, ``Bbar = [[0], [I]]``.
    sample_time_s : float or None
        T_s [s] of the sampled matrices below (None: not built).
    A, B : ndarray or None
        Eq. (2)'s zero-order hold ``e^{Abar T_s}`` and its input matrix.
    S : ndarray or None
        The sampled loop as the engine runs it: ``u_k = -K x_k`` held over T_s,
        ``S = A_d - B_d K`` (:func:`held_input_loop`).
    """

    vehicles: np.ndarray
    time_headway_s: float
    Kp: np.ndarray
    Kv: np.ndarray
    T: np.ndarray
    K: np.ndarray
    Abar: np.ndarray
    Bbar: np.ndarray
    sample_time_s: float | None = None
    A: np.ndarray | None = None
    B: np.ndarray | None = None
    S: np.ndarray | None = None


def closed_loop(
    gains: Gains,
    W: np.ndarray,
    theta: np.ndarray | float = 0.0,
    *,
    time_headway_s: float = 0.0,
    exogenous_lead: bool = False,
    sample_time_s: float | None = None,
) -> ClosedLoop:
    """Build the closed loop of the consensus law: continuous (eq. (2)) and sampled.

    Parameters
    ----------
    gains : Gains
        SI gains.
    W : ndarray, shape (N, N)
        Neighbour matrix from :func:`adjacency` (vehicle 0 the lead).
    theta : float or ndarray, shape (N,)
        Trigger theta^i of each vehicle (0: base gains; 1: with the add-on, eq. (4)).
    time_headway_s : float
        Time headway h of the spacing policy [s] (desired gap d + h v_i, eq. (1);
        0: constant spacing, the paper's eq. (2)).
    exogenous_lead : bool
        Keep only the followers' states (vehicle 0 drives by itself and is an input
        to them, as in the engine); False keeps the whole network of eq. (2).
    sample_time_s : float, optional
        T_s [s]: also build eq. (2)'s ZOH ``A, B`` and the held-input loop ``S``.

    Returns
    -------
    ClosedLoop
        Matrices over the kept vehicles (m = N - 1 with ``exogenous_lead``, else N).
    """
    W = np.asarray(W, dtype=float)
    h = float(time_headway_s)
    if not (np.isfinite(h) and h >= 0.0):
        raise InputError(
            f"controller.time_headway_s = {time_headway_s!r} is out of range: allowed >= 0 s"
        )
    n = W.shape[0]
    th = np.broadcast_to(np.asarray(theta, dtype=float), (n,))
    Lp = weighted_laplacian(W, gains.cp + th * gains.delta_cp)
    Lv = weighted_laplacian(W, gains.cv + th * gains.delta_cv)
    keep = np.arange(1, n) if exogenous_lead else np.arange(n)
    m = keep.size
    eye, zero = np.eye(m), np.zeros((m, m))
    Kp = gains.cp0 * eye + Lp[np.ix_(keep, keep)]
    Kv = gains.cv0 * eye + Lv[np.ix_(keep, keep)]
    T = ((keep[None, :] <= keep[:, None]) & (keep[None, :] >= 1)).astype(float)
    Kv_eff = Kv if h == 0.0 else Kv + h * Kp @ T
    K = np.hstack([Kp, Kv_eff])
    Abar = np.block([[zero, eye], [-Kp, -Kv_eff]])
    Bbar = np.vstack([zero, eye])
    A = B = S = None
    ts = None
    if sample_time_s is not None:
        ts = float(sample_time_s)
        A, B = zoh_discretize(Abar, Bbar, ts)
        S = held_input_loop(K, ts)
    return ClosedLoop(keep, h, Kp, Kv, T, K, Abar, Bbar, ts, A, B, S)


def closed_loop_matrices(
    gains: Gains,
    W: np.ndarray,
    theta: np.ndarray | float = 0.0,
    time_headway_s: float = 0.0,
) -> tuple[np.ndarray, np.ndarray]:
    """Continuous closed loop (eq. (2)): ``x' = Abar x + Bbar rho``, ``x = [p; v]``.

    The whole network (lead included) from :func:`closed_loop`.

    Parameters
    ----------
    gains : Gains
        SI gains.
    W : ndarray, shape (N, N)
        Neighbour matrix from :func:`adjacency`.
    theta : float or ndarray, shape (N,)
        Trigger theta^i of each vehicle (0: base gains; 1: with the add-on, eq. (4)).
    time_headway_s : float
        Time headway h [s] (state ``[xi; w]`` of :class:`ClosedLoop` when h > 0).

    Returns
    -------
    Abar : ndarray, shape (2N, 2N)
    Bbar : ndarray, shape (2N, N)
    """
    cl = closed_loop(gains, W, theta, time_headway_s=time_headway_s)
    return cl.Abar, cl.Bbar


def zoh_discretize(Abar: np.ndarray, Bbar: np.ndarray, ts: float) -> tuple[np.ndarray, np.ndarray]:
    """Zero-order-hold discretisation ``A = e^{Abar Ts}``, ``B = int_0^Ts e^{Abar t} dt Bbar``.

    Computed exactly from the exponential of the block matrix ``[[Abar, Bbar], [0, 0]] Ts``
    (Van Loan 1978), valid for singular ``Abar``.
    """
    if not ts > 0:
        raise InputError(f"controller.sample_time_s = {ts!r} is out of range: allowed (0, 1] s")
    n, m = Bbar.shape
    M = np.zeros((n + m, n + m))
    M[:n, :n] = Abar
    M[:n, n:] = Bbar
    E = scipy.linalg.expm(M * ts)
    return E[:n, :n], E[:n, n:]


class StabilityWarning(UserWarning):
    """The chosen gains give an unstable closed loop."""


def block_eigvals(M: np.ndarray) -> np.ndarray:
    """Eigenvalues of a closed-loop matrix over states ``[p_1..p_n, v_1..v_n]``.

    Predecessor-type graphs make it block lower-triangular in the per-vehicle order
    (p_1, v_1, p_2, v_2, ...) with repeated 2x2 diagonal blocks: such a matrix is
    defective and a general eigensolver loses accuracy like eps^(1/k) for k-fold
    roots (tens of percent for long strings). Then the eigenvalues are taken from
    the 2x2 diagonal blocks, exactly; otherwise :func:`numpy.linalg.eigvals`.
    """
    m = M.shape[0] // 2
    perm = np.ravel(np.column_stack([np.arange(m), np.arange(m, 2 * m)]))
    P = M[np.ix_(perm, perm)]
    if not np.any(np.triu(P, 2)[::2, :] != 0) and not np.any(np.triu(P, 1)[1::2, :] != 0):
        return np.concatenate([np.linalg.eigvals(P[2 * i : 2 * i + 2, 2 * i : 2 * i + 2])
                               for i in range(m)])  # fmt: skip
    return np.linalg.eigvals(M)


def held_input_loop(K: np.ndarray, ts: float) -> np.ndarray:
    """``A_d - B_d K``: double integrators with the feedback ``u_k = -K x_k`` held over T_s.

    Parameters
    ----------
    K : ndarray, shape (n, 2n)
        Feedback on the state ``x = [p; v]`` [1/s^2, 1/s].
    ts : float
        Hold time T_s [s].

    Returns
    -------
    ndarray, shape (2n, 2n)
        With ``A_d = [[I, T_s I], [0, I]]`` and ``B_d = [[T_s^2/2 I], [T_s I]]``.
    """
    n = K.shape[0]
    eye, zero = np.eye(n), np.zeros((n, n))
    Ad = np.block([[eye, ts * eye], [zero, eye]])
    Bd = np.vstack([0.5 * ts * ts * eye, ts * eye])
    return Ad - Bd @ K


def sampled_loop_matrix(
    gains: Gains,
    W: np.ndarray,
    ts: float,
    theta: np.ndarray | float = 0.0,
    time_headway_s: float = 0.0,
) -> np.ndarray:
    """Closed loop of the *sampled* controller: u held over T_s (the engine's zero-order hold).

    Each vehicle is a double integrator whose input u_k = -[c_0^p I + L_{c^p},
    c_0^v I + L_{c^v}] x_k (eq. (5); with the headway ``-K x_k`` of :class:`ClosedLoop`)
    is held over a period: ``x_{k+1} = (A_d - B_d K) x_k`` with
    ``A_d = [[I, T_s I], [0, I]]`` and ``B_d = [[T_s^2/2 I], [T_s I]]``. Unlike
    e^{Abar T_s} of eq. (2) (the continuous loop sampled), it can be unstable for a
    stable Abar when T_s is long.  The whole network, from :func:`closed_loop`.

    Returns
    -------
    ndarray, shape (2N, 2N)
    """
    if not ts > 0:
        raise InputError(f"controller.sample_time_s = {ts!r} is out of range: allowed (0, 1] s")
    return held_input_loop(closed_loop(gains, W, theta, time_headway_s=time_headway_s).K, ts)


def check_stability(
    gains: Gains,
    W: np.ndarray,
    ts: float,
    theta: np.ndarray | float = 0.0,
    warn: bool = True,
    exogenous_lead: bool = False,
    time_headway_s: float = 0.0,
) -> dict[str, float | bool]:
    """Eigenvalue check of the closed loop: continuous (eq. (2)), its ZOH, and sampled control.

    Parameters
    ----------
    gains : Gains
        SI gains.
    W : ndarray, shape (N, N)
        Neighbour matrix.
    ts : float
        Sampling time T_s [s].
    theta : float or ndarray, shape (N,)
        Trigger of each vehicle.
    warn : bool
        Warn with :class:`StabilityWarning` when unstable.
    exogenous_lead : bool
        Check only the followers (vehicle 0 drives by itself, as in the engine);
        False checks the whole network of eq. (2).
    time_headway_s : float
        Time headway h of the spacing policy [s] (``controller.time_headway_s``);
        the loop is :func:`closed_loop`'s.

    Returns
    -------
    dict
        ``max_real_eig_per_s`` (largest real part of the eigenvalues of Abar, 1/s),
        ``spectral_radius`` (of A = e^{Abar T_s}, eq. (2)'s ZOH), ``sampled_spectral_radius``
        (of the controller held over T_s, :attr:`ClosedLoop.S`) and ``stable``
        (all three indicate asymptotic stability).
    """
    cl = closed_loop(
        gains,
        W,
        theta,
        time_headway_s=time_headway_s,
        exogenous_lead=exogenous_lead,
        sample_time_s=ts,
    )
    max_re = float(np.max(block_eigvals(cl.Abar).real))
    rho = float(np.max(np.abs(block_eigvals(cl.A))))
    rho_s = float(np.max(np.abs(block_eigvals(cl.S))))
    stable = max_re < 0.0 and rho < 1.0 and rho_s < 1.0
    if warn and not stable:
        warnings.warn(
            f"unstable closed loop: max Re(eig(Abar)) = {max_re:.4g} 1/s, spectral radius "
            f"of A = {rho:.6g}, of the sampled loop at T_s = {ts:g} s = {rho_s:.6g} "
            "(needs < 0, < 1 and < 1)",
            StabilityWarning,
            stacklevel=2,
        )
    return {
        "max_real_eig_per_s": max_re,
        "spectral_radius": rho,
        "sampled_spectral_radius": rho_s,
        "stable": stable,
    }


def consensus_input(i, p, v, W, theta_i, cp, cv, cp0, cv0, dcp, dcv) -> float:
    """Control input u^i of eq. (4) for vehicle i from error vectors p, v [m, m/s].

    A Python convenience for analysis and tests over the one definition of the law,
    :func:`v2xsafety.control.laws.consensus.consensus_law` (which the engine runs).

    Parameters
    ----------
    i : int
        Vehicle index.
    p, v : 1-D float arrays
        Position and speed errors p^j, v^j of all vehicles.
    W : 2-D float array
        Neighbour matrix (row i lists N_i).
    theta_i : float
        Trigger theta_k^i (eq. (3)): 1 with the add-on, 0 without.
    cp, cv, cp0, cv0, dcp, dcv : float
        SI gains.

    Returns
    -------
    float
        u^i [m/s^2].
    """
    from v2xsafety.control.laws.base import N_OBS, O_P, O_VE
    from v2xsafety.control.laws.consensus import CODE, consensus_law

    obs = np.zeros((len(p), N_OBS))
    obs[:, O_P] = p
    obs[:, O_VE] = v
    row = np.array([CODE, cp, cv, cp0, cv0, dcp, dcv], dtype=float)
    W = np.ascontiguousarray(W, dtype=float)
    return float(consensus_law(int(i), obs, W, float(theta_i), row))


@functools.lru_cache(maxsize=512)
def _known_stable(gains: Gains, topology: str, n: int, ts: float, h: float) -> bool:
    """Whether the followers' loop is stable with and without the add-on (cached).

    :func:`check_stability` runs ``scipy.linalg.expm`` and eigensolvers on matrices of a
    few rows; with a multi-threaded BLAS each call kept its threads spinning for about
    10 ms of CPU (measured: ``require_stable`` on Case 2, 11.6 ms CPU per call on the
    shared 2-core machine, 0.5 ms with one BLAS thread), paid again by every
    ``simulate_platoon`` call of a sweep, a search or a budget probe with the same
    gains.  It is a pure function of the key, so nothing an output holds changes; a
    failing key still runs the full check in :func:`require_stable` (which raises or
    warns as before).
    """
    W = adjacency(n, topology)
    return all(
        check_stability(gains, W, ts, theta, warn=False, exogenous_lead=True,
                        time_headway_s=h)["stable"]  # fmt: skip
        for theta in (0.0, 1.0)
    )


def require_stable(
    consensus: ConsensusParams, controller: ControllerParams, n_vehicles: int | None = None
) -> None:
    """Refuse a consensus controller whose followers' closed loop is unstable.

    Checks :func:`check_stability` (lead exogenous, the scenario's time headway) without
    and with the add-on (theta = 0 and 1); unless ``controller.allow_unstable`` is set,
    an unstable loop is an InputError naming the gain fields (with it, a
    StabilityWarning).  Used by the engine, ``bounds`` and ``tune`` alike.

    Parameters
    ----------
    consensus : ConsensusParams
        The law's gains, ``[consensus]``.
    controller : ControllerParams
        The engine's settings ``[controller]``: ``topology``, ``sample_time_s``,
        ``time_headway_s`` and ``allow_unstable``.
    n_vehicles : int
        Vehicles of the platoon, the lead included.

    ``require_stable(controller, n_vehicles)``, the call before issue 22, still works
    (the gains the ``[controller]`` section stands for), with a DeprecationWarning.
    """
    if n_vehicles is None and isinstance(consensus, ControllerParams):
        warnings.warn(
            "require_stable(controller, n_vehicles) is deprecated (issue 22): call "
            "require_stable(consensus, controller, n_vehicles) with the [consensus] section",
            DeprecatedInterfaceWarning,
            stacklevel=2,
        )
        consensus, controller, n_vehicles = consensus.gains_section(), consensus, controller
    gains = Gains.from_params(consensus)
    key = (gains, controller.topology, int(n_vehicles), float(controller.sample_time_s),
           float(controller.time_headway_s))  # fmt: skip
    if _known_stable(*key):
        return  # checked before: a stable loop neither raises nor warns
    W = adjacency(n_vehicles, controller.topology)
    for theta in (0.0, 1.0):
        st = check_stability(
            gains, W, controller.sample_time_s, theta, exogenous_lead=True,
            time_headway_s=controller.time_headway_s, warn=controller.allow_unstable,
        )  # fmt: skip
        if not st["stable"] and not controller.allow_unstable:
            raise InputError(
                "consensus.cp, cv, cp0, cv0, delta_cp, delta_cv give an unstable closed loop "
                f"{'with' if theta else 'without'} the add-on: max Re(eig) = "
                f"{st['max_real_eig_per_s'] + 0.0:.4g} 1/s, spectral radius of the loop "
                f"sampled at controller.sample_time_s = {st['sampled_spectral_radius']:.4g} "
                "(allowed < 0 and < 1); choose stable gains or set "
                "controller.allow_unstable = true"
            )
