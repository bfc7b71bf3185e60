"""String stability of the consensus law: how a lead's manoeuvre propagates down the string.

The paper analyses one follower; a platoon of N vehicles under eq. (1)/(4) also has to
keep disturbances from growing from vehicle to vehicle (string stability; Seiler,
Pant and Hedrick, IEEE TAC 49(10), 2004; Ploeg, van de Wouw and Nijmeijer, IEEE
TCST 22(2), 2014). This module linearises the engine's error convention
(docs/model.md section 4) about a common cruising speed and gives, for every
follower i, the frequency response from the lead's acceleration a_0 to its
spacing error

.. math::

    e_i = (x_{i-1} - x_i) - d - h v_i \\qquad [m]

(bumper-independent; positive when the gap is larger than desired).

Linear model (followers 1..N-1, lead exogenous). With :math:`\\xi_i = x_i - x_0`,
:math:`w_i = \\dot\\xi_i`, the engine's errors are
:math:`p^i = \\xi_i + i d + h \\sum_{m \\le i} v_m`, :math:`v^i = w_i`, and
:math:`\\ddot\\xi_i = u_i - a_0` with u from eq. (4). In the Laplace domain, with
:math:`V_0 = A_0 / s` and T the lower-triangular matrix of ones,

.. math::

    \\left[s^2 I + s K_v + K_p (I + h s T)\\right] \\Xi
        = -\\left(\\mathbf 1 + \\frac{h}{s} K_p T \\mathbf 1\\right) A_0,        \\qquad (S.1)

:math:`K_p = c_0^p I + L_{c^p}`, :math:`K_v = c_0^v I + L_{c^v}` (follower rows and
columns of eq. (5)'s matrices), and
:math:`E_i = \\Xi_{i-1} - \\Xi_i - h (s \\Xi_i + A_0/s)` (:math:`\\Xi_0 = 0`).

For the predecessor topology with constant spacing (h = 0) this reduces to the
closed forms

.. math::

    E_1 = \\frac{A_0}{D(s)}, \\qquad E_i = H(s) E_{i-1}\\;(i \\ge 2), \\qquad
    H(s) = \\frac{c^v s + c^p}{s^2 + (c^v + c_0^v) s + c^p + c_0^p}          \\qquad (S.2)

with D(s) the denominator of H (tested). The string is called string stable here
when no follower's spacing error is amplified by its predecessor's at any frequency:
:math:`\\sup_\\omega |G_i(j\\omega)| / |G_{i-1}(j\\omega)| \\le 1` for i >= 2
(for (S.2) exactly :math:`\\|H\\|_\\infty \\le 1`, the L2 string stability of Ploeg et al.).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.optimize

from v2xsafety.control.consensus import Gains, adjacency, block_eigvals, closed_loop
from v2xsafety.errors import InputError

__all__ = [
    "StringStability",
    "closed_loop_modes",
    "stability_report",
    "spacing_error_response",
    "predecessor_transfer",
    "string_stability",
    "law_string_stability",
    "LOOPS",
]

# [rad/s] frequency grid of the search; refined around each peak
_OMEGA = np.logspace(-3.0, 3.0, 1201)


def spacing_error_response(
    gains: Gains,
    W: np.ndarray,
    omega_rad_s: np.ndarray,
    theta: float = 0.0,
    time_headway_s: float = 0.0,
) -> np.ndarray:
    """Frequency response G_i(jω) = E_i / A_0 of every follower's spacing error, eq. (S.1).

    Parameters
    ----------
    gains : Gains
        SI gains.
    W : ndarray, shape (N, N)
        Neighbour matrix (:func:`~v2xsafety.control.consensus.adjacency`), vehicle 0
        the lead; the lead's own row is ignored (it brakes by itself).
    omega_rad_s : ndarray, shape (F,)
        Angular frequencies ω > 0 [rad/s].
    theta : float
        Trigger θ of every follower (0: base gains, 1: with the add-on, eq. (4)).
    time_headway_s : float
        Time headway h of the spacing policy [s] (0: constant spacing).

    Returns
    -------
    ndarray of complex, shape (F, N-1)
        G_i(jω) [s^2] (spacing error in m per m/s^2 of lead acceleration), column
        i-1 for follower i.
    """
    W = np.asarray(W, dtype=float)
    n = W.shape[0]
    if n < 2:
        raise InputError("string stability needs at least 2 vehicles (a lead and a follower)")
    w = np.asarray(omega_rad_s, dtype=float)
    if not np.all(w > 0):
        raise InputError("omega_rad_s must be positive [rad/s]")
    cl = closed_loop(gains, W, float(theta), time_headway_s=time_headway_s, exogenous_lead=True)
    h, Kp, Kv, T = cl.time_headway_s, cl.Kp, cl.Kv, cl.T
    m = n - 1
    eye = np.eye(m)
    one = np.ones(m)
    KpT = Kp @ T
    KpT1 = KpT @ one
    out = np.empty((w.size, m), dtype=complex)
    chunk = max(1, 2_000_000 // (m * m))  # frequencies per batched solve (~32 MB)
    for k0 in range(0, w.size, chunk):
        s = 1j * w[k0 : k0 + chunk, None, None]
        M = s * s * eye + s * Kv + Kp + h * s * KpT
        rhs = -(one + (h / s[:, :, 0]) * KpT1)
        xi = np.linalg.solve(M, rhs[..., None])[..., 0]  # Xi / A_0, shape (F, m)
        prev = np.concatenate([np.zeros((xi.shape[0], 1)), xi[:, :-1]], axis=1)
        out[k0 : k0 + chunk] = prev - xi - h * (s[:, :, 0] * xi + 1.0 / s[:, :, 0])
    return out


def predecessor_transfer(gains: Gains, omega_rad_s: np.ndarray, theta: float = 0.0) -> np.ndarray:
    """Closed form H(jω) of (S.2): predecessor topology, constant spacing.

    Parameters
    ----------
    gains : Gains
        SI gains.
    omega_rad_s : ndarray
        Angular frequencies [rad/s].
    theta : float
        Trigger θ (adds Δc^p, Δc^v to c^p, c^v).

    Returns
    -------
    ndarray of complex
        H(jω), dimensionless: E_i / E_{i-1} for i >= 2.
    """
    s = 1j * np.asarray(omega_rad_s, dtype=float)
    kp = gains.cp + theta * gains.delta_cp
    kv = gains.cv + theta * gains.delta_cv
    return (kv * s + kp) / (s * s + (kv + gains.cv0) * s + kp + gains.cp0)


@dataclass(frozen=True)
class StringStability:
    """String stability of one gain set (θ) on one topology.

    Attributes
    ----------
    peak_gain_s2 : ndarray, shape (N-1,)
        ‖G_i‖_∞ per follower [s^2]: the largest spacing error per unit of lead
        acceleration amplitude [m per m/s^2].
    peak_frequency_rad_s : ndarray, shape (N-1,)
        Frequency of that peak [rad/s].
    max_ratio : float
        max over i >= 2 and ω of |G_i(jω)| / |G_{i-1}(jω)|; NaN with one follower.
    max_ratio_frequency_rad_s : float
        Where it occurs [rad/s].
    string_stable : bool or None
        ``max_ratio <= 1`` (within 1e-9). None with one follower, or when the closed
        loop itself is unstable (then every other field is NaN).

    Frequencies come from a grid of 1201 points over [1e-3, 1e3] rad/s refined
    around the maximum: a value at 1e-3 rad/s is the low-frequency limit.
    """

    theta: float
    time_headway_s: float
    topology: str
    peak_gain_s2: np.ndarray
    peak_frequency_rad_s: np.ndarray
    max_ratio: float
    max_ratio_frequency_rad_s: float
    string_stable: bool | None

    def to_dict(self) -> dict:
        return {
            "theta": self.theta,
            "time_headway_s": self.time_headway_s,
            "topology": self.topology,
            "peak_gain_s2": self.peak_gain_s2.tolist(),
            "peak_frequency_rad_s": self.peak_frequency_rad_s.tolist(),
            "max_ratio": self.max_ratio,
            "max_ratio_frequency_rad_s": self.max_ratio_frequency_rad_s,
            "string_stable": self.string_stable,
        }


def _refine_max(f, k: int, grid: np.ndarray = _OMEGA) -> tuple[float, float]:
    """Maximise f(ω) near grid index k (bounded search in log ω); returns (ω, f)."""
    lo = np.log(grid[max(k - 1, 0)])
    hi = np.log(grid[min(k + 1, grid.size - 1)])
    if hi <= lo:
        return float(grid[k]), float(f(grid[k]))
    r = scipy.optimize.minimize_scalar(
        lambda lw: -f(np.exp(lw)), bounds=(lo, hi), method="bounded", options={"xatol": 1e-10}
    )
    w_best = float(np.exp(r.x))
    if f(w_best) >= f(grid[k]):
        return w_best, float(f(w_best))
    return float(grid[k]), float(f(grid[k]))


def _ratio(num, den, tiny: float):
    """|G_i| / |G_{i-1}|, 0 where both vanish (a follower whose spacing error is
    identically zero amplifies nothing), inf where only the predecessor's does."""
    num = np.asarray(num, dtype=float)
    den = np.asarray(den, dtype=float)
    with np.errstate(divide="ignore", invalid="ignore"):
        r = np.where(den > tiny, num / np.where(den > tiny, den, 1.0), np.inf)
    return np.where((num <= tiny) & (den <= tiny), 0.0, r)


def string_stability(
    gains: Gains,
    n_vehicles: int,
    topology: str = "predecessor",
    theta: float = 0.0,
    time_headway_s: float = 0.0,
) -> StringStability:
    """Peak spacing-error gains and the vehicle-to-vehicle amplification, eq. (S.1).

    Parameters
    ----------
    gains : Gains
        SI gains.
    n_vehicles : int
        Vehicles N in the string, the lead included (>= 2).
    topology : str
        Neighbour graph (see :func:`~v2xsafety.control.consensus.adjacency`).
    theta : float
        0 (base gains) or 1 (add-on active on every follower).
    time_headway_s : float
        Time headway h [s].

    Returns
    -------
    StringStability
    """
    if isinstance(n_vehicles, bool) or not isinstance(n_vehicles, int | np.integer):
        raise InputError(
            f"number of vehicles = {n_vehicles!r} has the wrong type: expected an integer"
        )
    if not 2 <= n_vehicles <= 200:
        raise InputError(f"number of vehicles = {n_vehicles!r} is out of range: allowed [2, 200]")
    W = adjacency(int(n_vehicles), topology)
    modes = closed_loop_modes(gains, W, theta, time_headway_s=time_headway_s)
    if not modes["max_real_eig_per_s"] < 0.0:
        # no steady state to amplify: the frequency responses are not the loop's behaviour
        m = int(n_vehicles) - 1
        nan = np.full(m, np.nan)
        return StringStability(theta, time_headway_s, topology, nan, nan, np.nan, np.nan, None)

    def resp(w):
        return spacing_error_response(gains, W, np.atleast_1d(w), theta, time_headway_s)

    G = np.abs(resp(_OMEGA))
    m = G.shape[1]
    peaks = np.empty(m)
    freqs = np.empty(m)
    for i in range(m):
        freqs[i], peaks[i] = _refine_max(
            lambda w, i=i: float(np.abs(resp(w))[0, i]), int(np.argmax(G[:, i]))
        )
    if m < 2:
        return StringStability(
            theta, time_headway_s, topology, peaks, freqs, float("nan"), float("nan"), None
        )
    tiny = 1e-12 * float(G.max())
    ratio = _ratio(G[:, 1:], G[:, :-1], tiny)
    k, i = np.unravel_index(int(np.argmax(ratio)), ratio.shape)

    def ratio_at(w, i=i):
        g = np.abs(resp(w))[0]
        return float(_ratio(g[i + 1], g[i], tiny))

    w_r, r_max = _refine_max(ratio_at, int(k))
    if r_max == 0.0:
        w_r = float("nan")  # no amplification at any frequency
    return StringStability(
        theta, time_headway_s, topology, peaks, freqs, r_max, w_r, bool(r_max <= 1.0 + 1e-9)
    )


def closed_loop_modes(
    gains: Gains,
    W: np.ndarray,
    theta: float = 0.0,
    sample_time_s: float | None = None,
    time_headway_s: float = 0.0,
) -> dict[str, float]:
    """Eigen-summary of the followers' closed loop (lead exogenous).

    Parameters
    ----------
    gains : Gains
        SI gains.
    W : ndarray, shape (N, N)
        Neighbour matrix, vehicle 0 the lead.
    theta : float
        Trigger θ of every follower.
    sample_time_s : float, optional
        Controller sampling time T_s [s]; adds the two spectral radii.
    time_headway_s : float
        Time headway h [s].

    Returns
    -------
    dict
        ``max_real_eig_per_s`` [1/s] and ``min_damping_ratio`` (-Re λ/|λ|; 1 for a real
        mode) of ``Abar_f = [[0, I], [-K_p, -K_v - h K_p T]]`` (state (ξ, w) of (S.1);
        h = 0: the follower rows and columns of eq. (2)); with ``sample_time_s``,
        ``zoh_spectral_radius`` of e^{Abar_f T_s} (eq. (2)'s ZOH: below 1 whenever
        Abar_f is stable) and ``sampled_spectral_radius`` of the loop with the input
        held over T_s, as the engine runs it; all from
        :func:`~v2xsafety.control.consensus.closed_loop` with the lead exogenous.
    """
    cl = closed_loop(
        gains,
        W,
        float(theta),
        time_headway_s=time_headway_s,
        exogenous_lead=True,
        sample_time_s=sample_time_s,
    )
    lam = block_eigvals(cl.Abar)
    mag = np.abs(lam)
    zeta = np.where(mag > 0, -lam.real / np.where(mag > 0, mag, 1.0), 1.0)
    out = {"max_real_eig_per_s": float(lam.real.max()), "min_damping_ratio": float(zeta.min())}
    if sample_time_s is not None:
        out["zoh_spectral_radius"] = float(np.max(np.abs(block_eigvals(cl.A))))
        out["sampled_spectral_radius"] = float(np.max(np.abs(block_eigvals(cl.S))))
    return out


#: Loops of :func:`law_string_stability`: the engine's, and eq. (2)'s continuous model.
LOOPS = ("held", "continuous")


def _grid(loop: str, ts: float) -> np.ndarray:
    if loop == "continuous":
        return _OMEGA
    nyq = np.pi / ts  # [rad/s] the held loop's frequencies end at Nyquist
    return np.logspace(-3.0, np.log10(nyq), 1201)


def law_string_stability(
    scenario, n_vehicles: int, theta: float = 0.0, loop: str = "held", *, lin=None, veh=None
) -> dict:
    """String stability of the scenario's law on its vehicles, in the held or continuous loop.

    Parameters
    ----------
    scenario : Scenario
        Its ``controller.law`` (linearised by :mod:`v2xsafety.control.linear`), its
        vehicles (drive lag (L.1)), ``controller.sample_time_s`` and topology.
    n_vehicles : int
        Vehicles N, lead included (2 to 200).
    theta : float
        Trigger θ of every follower (0 or 1; no effect on a law without the add-on).
    loop : {"held", "continuous"}
        ``held``: the engine's loop, sampled and zero-order held at T_s with the drive lag,
        on the unit circle up to Nyquist π/T_s; ``continuous``: the law in continuous
        time on ideal actuators (eq. (2); for consensus exactly (S.1)).
    lin, veh : optional
        A :class:`~v2xsafety.control.linear.LinearLaw` and
        :class:`~v2xsafety.control.linear.VehicleLag` already built.

    Returns
    -------
    dict
        :meth:`StringStability.to_dict`'s fields (spacing errors per unit of the lead's
        acceleration [s^2]; ``max_ratio`` the largest |G_i/G_{i-1}|, i >= 2) and
        ``max_accel_ratio`` / ``max_accel_ratio_frequency_rad_s``, the largest
        |A_i/A_{i-1}| over i >= 1 (Ploeg et al. 2014's Γ_i), ``loop``, ``stable`` (the
        loop's own stability) and, held, ``nyquist_rad_s``.
    """
    from v2xsafety.control import linear as L
    from v2xsafety.control.consensus import adjacency

    n = _checked_string(n_vehicles, loop)
    ts = scenario.controller.sample_time_s
    h_ctrl = scenario.controller.time_headway_s
    W = adjacency(n, scenario.controller.topology)
    if veh is None:
        veh = L.vehicle_lags(scenario, n)
    if lin is None:
        lin = L.law_linearization(scenario, n, W, theta, veh.speed_mps)
    modes = L.loop_modes(lin, veh, h_ctrl, ts)
    stable = (
        modes["held_spectral_radius"] < 1.0 if loop == "held" else modes["max_real_eig_per_s"] < 0.0
    )
    grid = _grid(loop, ts)
    out: dict = {"loop": loop, "theta": float(theta), "time_gap_s": lin.time_gap_s,
                 "stable": bool(stable)}  # fmt: skip
    if loop == "held":
        out["nyquist_rad_s"] = float(np.pi / ts)
    if not stable:
        nan = float("nan")
        out.update(peak_gain_s2=[nan] * (n - 1), peak_frequency_rad_s=[nan] * (n - 1),
                   max_ratio=nan, max_ratio_frequency_rad_s=nan, max_accel_ratio=nan,
                   max_accel_ratio_frequency_rad_s=nan, string_stable=None)  # fmt: skip
        return out
    lp = L.Loop(lin, veh, h_ctrl, loop, ts)
    r = lp.response(grid)
    G, A = np.abs(r["e"]), np.abs(r["a"])
    freqs, peaks = _parabolic_max(grid, G)
    wa, ra = _accel_ratio(lp, grid, A)
    out.update(
        peak_gain_s2=peaks.tolist(),
        peak_frequency_rad_s=freqs.tolist(),
        max_accel_ratio=ra,
        max_accel_ratio_frequency_rad_s=wa,
    )
    out.update(_spacing_ratio(lp, grid, G, r["scale"]))
    return out


def _checked_string(n_vehicles, loop: str) -> int:
    """N as an int, 2 to 200, and ``loop`` one of :data:`LOOPS`; else InputError."""
    n = int(n_vehicles)
    if not 2 <= n <= 200:
        raise InputError(f"number of vehicles = {n_vehicles!r} is out of range: allowed [2, 200]")
    if loop not in LOOPS:
        raise InputError(f"loop = {loop!r} is not allowed: choose held or continuous")
    return n


def _accel_ratio(lp, grid: np.ndarray, A: np.ndarray) -> tuple[float, float]:
    """The frequency [rad/s] and value of the largest |A_i/A_{i-1}| over i >= 1 (Ploeg et
    al. 2014's Γ_i), refined about the grid's maximum."""
    ar = _ratio_tiny(A[:, 1:], A[:, :-1], 1e-12 * float(A.max()))
    ka, ia = np.unravel_index(int(np.argmax(ar)), ar.shape)
    wa, ra = _local_max(lp, grid, ar[:, ia:ia + 1],
                        lambda rr: _ratio_tiny(np.abs(rr["a"][:, ia + 1:ia + 2]),
                                               np.abs(rr["a"][:, ia:ia + 1]),
                                               1e-12 * float(A.max())))  # fmt: skip
    return float(wa[0]), float(ra[0])


def _spacing_ratio(lp, grid: np.ndarray, G: np.ndarray, scale: np.ndarray) -> dict:
    """The largest |G_i/G_{i-1}| over i >= 2 (refined about the grid's maximum), where and
    for which follower, and the verdict ``string_stable``; NaN and None below 3 vehicles.

    Spacing errors below 1e-8 of the lead's own motion (``scale``) are round-off (zero):
    the laws whose ideal loop keeps them at zero (ACC, CACC) would otherwise give ratios
    of noise.
    """
    if G.shape[1] < 2:
        return {"max_ratio": float("nan"), "max_ratio_frequency_rad_s": float("nan"),
                "string_stable": None}  # fmt: skip
    tiny_e = np.maximum(1e-8 * scale[:, None], 1e-300)
    ratio = _ratio_tiny(G[:, 1:], G[:, :-1], tiny_e)
    k, i = np.unravel_index(int(np.argmax(ratio)), ratio.shape)

    def ratio_of(rr, i=i):
        g = np.abs(rr["e"])
        return _ratio_tiny(g[:, i + 1:i + 2], g[:, i:i + 1], 1e-8 * rr["scale"][:, None])

    wr, rmax = _local_max(lp, grid, ratio[:, i:i + 1], ratio_of)
    w_r, r_max = float(wr[0]), float(rmax[0])
    if r_max == 0.0:
        w_r = float("nan")
    # where the largest ratio sits relative to its denominator's peak: a value << 1 is a
    # notch of |G_{i-1}|, where a large ratio amplifies a small error (cli/stability.py
    # then says so beside the verdict)
    den = G[:, i]
    den_rel = float(den[k] / den.max()) if den.max() > 0 else float("nan")
    return {"max_ratio": r_max, "max_ratio_frequency_rad_s": w_r,
            "max_ratio_follower": int(i) + 2, "max_ratio_denominator_rel": den_rel,
            "string_stable": bool(r_max <= 1.0 + 1e-9)}  # fmt: skip


def _ratio_tiny(num, den, tiny):
    """:func:`_ratio` with a floor ``tiny`` that may vary with frequency."""
    num = np.asarray(num, dtype=float)
    den = np.asarray(den, dtype=float)
    tiny = np.broadcast_to(tiny, num.shape)
    with np.errstate(divide="ignore", invalid="ignore"):
        r = np.where(den > tiny, num / np.where(den > tiny, den, 1.0), np.inf)
    return np.where((num <= tiny) & (den <= tiny), 0.0, r)


def _parabolic_max(grid: np.ndarray, values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per column of ``values`` (F, m): the maximum, refined by the parabola in log ω
    through the grid maximum and its neighbours (no further evaluations: the per-follower
    peaks of long strings would cost m more solves).  Returns (frequencies, maxima)."""
    m = values.shape[1]
    ks = np.argmax(values, axis=0)
    lw = np.log(grid)
    wf, vf = grid[ks].astype(float), values[ks, np.arange(m)].astype(float)
    inner = (ks > 0) & (ks < grid.size - 1)
    for c in np.nonzero(inner)[0]:
        k = ks[c]
        x = lw[k - 1:k + 2]
        y = values[k - 1:k + 2, c]
        den = (x[0] - x[1]) * (x[0] - x[2]) * (x[1] - x[2])
        a = (x[2] * (y[1] - y[0]) + x[1] * (y[0] - y[2]) + x[0] * (y[2] - y[1])) / den
        b = x[2] ** 2 * (y[0] - y[1]) + x[1] ** 2 * (y[2] - y[0]) + x[0] ** 2 * (y[1] - y[2])
        b /= den
        if a < 0.0:
            xv = -b / (2.0 * a)
            if x[0] <= xv <= x[2]:
                yv = a * xv * xv + b * xv + (y[0] - a * x[0] ** 2 - b * x[0])
                if yv >= vf[c]:
                    wf[c], vf[c] = np.exp(xv), yv
    return wf, vf


def _local_max(lp, grid: np.ndarray, values: np.ndarray, f, points: int = 201):
    """Per column of ``values`` (F, m) on ``grid``: the maximum, refined on a fine log
    grid over the two grid intervals around the grid maximum (``f(response)`` gives the
    columns at any frequencies).  Returns (frequencies, maxima), each shape (m,)."""
    m = values.shape[1]
    ks = np.argmax(values, axis=0)
    lo = np.log(grid[np.maximum(ks - 1, 0)])
    hi = np.log(grid[np.minimum(ks + 1, grid.size - 1)])
    t = np.linspace(0.0, 1.0, points)
    fine = np.exp(lo[:, None] + (hi - lo)[:, None] * t[None, :])  # (m, points)
    vals = f(lp.response(fine.ravel()))  # (m * points, m_cols)
    if vals.shape[1] == 1:
        vals = vals[:, 0].reshape(m, points)
    else:
        vals = vals.reshape(m, points, vals.shape[1])[np.arange(m), :, np.arange(m)]
    best = np.argmax(vals, axis=1)
    w_best = fine[np.arange(m), best].copy()
    v_best = vals[np.arange(m), best].copy()
    for c in range(m):  # a bounded scalar search between the fine grid's neighbours
        b0, b1 = max(best[c] - 1, 0), min(best[c] + 1, points - 1)
        lo_c, hi_c = np.log(fine[c, b0]), np.log(fine[c, b1])
        if hi_c <= lo_c:
            continue

        def neg(lw, c=c):
            return -float(np.ravel(f(lp.response(np.array([np.exp(lw)]))))[c if m > 1 else 0])

        r = scipy.optimize.minimize_scalar(neg, bounds=(lo_c, hi_c), method="bounded",
                                           options={"xatol": 1e-10})  # fmt: skip
        if -r.fun > v_best[c]:
            w_best[c], v_best[c] = float(np.exp(r.x)), -float(r.fun)
    v_grid = values[ks, np.arange(m)]
    take_grid = v_grid > v_best
    return np.where(take_grid, grid[ks], w_best), np.where(take_grid, v_grid, v_best)


def warned_law_note(scenario) -> str | None:
    """Why the θ = 1 analysis of a law that does not use the trigger is what it is.

    For consensus (eq. (4)'s add-on) and a plugin law with ``uses_trigger`` the
    linearisation takes θ and None is returned.  For any other law θ = 1 means the law's
    declared warning response (:func:`~v2xsafety.control.laws.warning_response_of`):
    none, and θ = 1 is θ = 0; or a response such as ACC's and CACC's brake-only mode
    and longer time gap, a saturation of the request at the cruise point (u = 0), which
    has no linearisation there: then θ = 1 is not analysed, and the note says why.
    """
    from v2xsafety.control.laws import _response_in, get_law

    law = get_law(scenario.controller.law)
    builtin = law.builtin_code >= 0
    if (builtin and law.name == "consensus") or (not builtin and law.uses_trigger):
        return None  # the linearisation takes theta: eq. (4)'s add-on, or the plugin's own
    response = _response_in(scenario, law)
    if response is None:
        return f"{law.name} ignores the road-side warning: theta = 1 is theta = 0"
    if builtin:  # acc, cacc: brake-only while warned (control/laws/acc.py, cacc.py)
        why = ("caps its request at 0 (brake-only), a saturation at the cruise point, so it "
               "has no linearisation there")  # fmt: skip
    else:
        why = "is not covered by the law's declared linearisation (it does not use theta)"
    return f"not analysed: the warned {law.name} law ({response}) {why}; simulate it instead"


def stability_report(scenario, n_vehicles: int) -> dict:
    """Everything ``v2xsafety stability`` prints, for the scenario's law and vehicles.

    Parameters
    ----------
    scenario : Scenario
        Validated scenario: ``controller.law`` (any law with a linearisation,
        :mod:`v2xsafety.control.linear`; else an InputError naming the law and
        ``stability``), its vehicles, ``controller`` (topology, T_s, headway) and
        ``comm.scheme`` (whether the add-on θ = 1 ever applies).
    n_vehicles : int
        Vehicles in the string, the lead included (2 to 200).

    Returns
    -------
    dict
        ``vehicles``, ``law``, ``linearization``, ``time_gap_s`` (the law's spacing
        policy), ``topology``, ``time_headway_s`` (``controller.time_headway_s``, the
        engine's eq. (1) errors), ``sample_time_s``, ``scheme``, ``addon_applies``,
        ``vehicle`` (drive lag, beta and drive margin of (L.1), the cruise speed), and
        for θ = 0 (``"base"``) and θ = 1 (``"addon"``): the loop modes
        (:func:`~v2xsafety.control.linear.loop_modes`; for consensus also
        :func:`closed_loop_modes`' spectral radii), ``"string"`` the held loop's
        :func:`law_string_stability` (the engine's) and ``"string_continuous"`` the
        continuous loop's.
    """
    from v2xsafety.comm.models import delivery_model
    from v2xsafety.control import linear as L
    from v2xsafety.control.consensus import adjacency
    from v2xsafety.control.laws import _response_in, get_law

    n = int(n_vehicles)
    law = get_law(scenario.controller.law)
    c = scenario.controller  # the engine's settings; the consensus gains: [consensus]
    gains = scenario.section_params("consensus")
    W = adjacency(n, c.topology)
    veh = L.vehicle_lags(scenario, n)
    out: dict = {"vehicles": n, "law": law.name}
    out["addon_note"] = addon_note = warned_law_note(scenario)
    for key, theta in (("base", 0.0), ("addon", 1.0)):
        if key == "addon" and addon_note is not None:
            # a law outside the trigger: the warning either does nothing (theta = 1 is
            # theta = 0) or switches it to a law that has no linearisation about cruise
            out[key] = out["base"] if _response_in(scenario, law) is None else None
            continue
        lin = L.law_linearization(scenario, n, W, theta, veh.speed_mps)
        if key == "base":
            out.update(
                linearization=lin.source,
                time_gap_s=lin.time_gap_s,
                topology=c.topology,
                time_headway_s=c.time_headway_s,
                sample_time_s=c.sample_time_s,
                gain_unit=gains.gain_unit,
                scheme=scenario.comm.scheme,
                addon_applies=bool(law.uses_trigger and delivery_model(scenario.comm.scheme)
                                   .has_warning),  # fmt: skip
                vehicle={
                    "drive_lag_s": veh.tau_s.tolist(),
                    "beta_per_s": veh.beta_per_s.tolist(),
                    "drive_margin_mps2": veh.drive_margin_mps2.tolist(),
                    "speed_mps": veh.speed_mps,
                },
            )
        r = L.loop_modes(lin, veh, c.time_headway_s, c.sample_time_s)
        if law.name == "consensus" and law.builtin_code >= 0:
            from v2xsafety.control.consensus import Gains

            cm = closed_loop_modes(Gains.from_params(gains), W, theta, c.sample_time_s,
                                   c.time_headway_s)  # fmt: skip
            r["sampled_spectral_radius"] = cm["sampled_spectral_radius"]
            r["zoh_spectral_radius"] = cm["zoh_spectral_radius"]
        r["string"] = law_string_stability(scenario, n, theta, "held", lin=lin, veh=veh)
        r["string_continuous"] = law_string_stability(
            scenario, n, theta, "continuous", lin=lin, veh=veh
        )
        out[key] = r
    return out
