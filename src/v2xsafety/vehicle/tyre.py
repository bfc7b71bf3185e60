"""Tyre curves of the braking model: the Magic Formula (1.6), its table (1.6a), the load
dependence (1.6b), PAC2002 (1.6c) and the slip ratio (1.5).

Scalar njit kernels on a packed parameter row ``vp[k]``.  The block step
(:mod:`.block`) gathers the table nodes itself (a gather inside a vectorized loop stops
LLVM's vectorizer, docs/model.md "Which loops vectorize") and calls :func:`magic_formula`
and :func:`pac_mu` from its scalar gather loop.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from v2xsafety.vehicle.layout import (
    _KAPPA_EPS,
    _SCALE_MIN,
    N_TAB,
    P_FZ_NOM,
    P_LOAD_DEP,
    P_MF_B,
    P_MF_C,
    P_MF_D,
    P_MF_E,
    P_PAC_FZ0,
    P_PCX,
    P_PDX1,
    P_PDX2,
    P_PEX1,
    P_PEX2,
    P_PEX3,
    P_PEX4,
    P_PHX1,
    P_PHX2,
    P_PKX1,
    P_PKX2,
    P_PKX2R,
    P_PKX3,
    P_PVX1,
    P_PVX2,
    P_TAB,
)

_jit = nb.njit(cache=True, fastmath=False, nogil=True, error_model="numpy")


@_jit
def magic_formula(kappa, b, c, d, e):
    """Friction coefficient mu(kappa) and its derivative d mu / d kappa, eq. (1.6).

    Parameters
    ----------
    kappa : float
        Slip ratio [-].
    b, c, d, e : float
        Magic Formula stiffness, shape, peak and curvature factors.

    Returns
    -------
    mu, dmu : float
        Friction coefficient [-] (sign of ``kappa``) and its slope [-].
    """
    bk = b * kappa
    at = math.atan(bk)
    inner = bk - e * (bk - at)
    phi = math.atan(inner)
    mu = d * math.sin(c * phi)
    dinner = b - e * (b - b / (1.0 + bk * bk))
    dmu = d * c * math.cos(c * phi) * dinner / (1.0 + inner * inner)
    return mu, dmu


@_jit
def hermite(x, t, y0, m0, y1, m1):
    """mu and d mu / d kappa of one table interval (1.6a) at position ``t``; mu odd in x."""
    t2 = t * t
    t3 = t2 * t
    val = (2.0 * t3 - 3.0 * t2 + 1.0) * y0 + (t3 - 2.0 * t2 + t) * m0
    val += (3.0 * t2 - 2.0 * t3) * y1 + (t3 - t2) * m1
    der = (6.0 * t2 - 6.0 * t) * (y0 - y1) + (3.0 * t2 - 4.0 * t + 1.0) * m0
    der += (3.0 * t2 - 2.0 * t) * m1
    der *= N_TAB
    return (-val if x < 0.0 else val), der


@_jit
def mf_table(vp, i, kappa):
    """mu(kappa) and d mu / d kappa from row ``i``'s Magic Formula table, eq. (1.6a).

    Piecewise cubic Hermite interpolation of the exact formula (1.6) on
    ``N_TAB`` equal intervals of |kappa| in [0, 1] (nodes hold the exact value
    and slope), using mu(-kappa) = -mu(kappa).  Interpolation error < 2e-6 in mu for
    every preset (tested); much cheaper than evaluating (1.6) with its two atan, sin, cos.
    """
    s = kappa if kappa >= 0.0 else -kappa
    u = s * N_TAB
    j = int(u)
    if j >= N_TAB:
        j = N_TAB - 1
    t = u - j
    hh = 1.0 / N_TAB
    base = P_TAB + 2 * j
    y0 = vp[i, base]
    m0 = vp[i, base + 1] * hh
    y1 = vp[i, base + 2]
    m1 = vp[i, base + 3] * hh
    return hermite(kappa, t, y0, m0, y1, m1)


@_jit
def slip_ratio(omega, v, r_e):
    """kappa = (R_e omega - v) / max(R_e omega, v), eq. (1.5); 0 at standstill."""
    rw = r_e * omega
    m = rw if rw > v else v
    if m < _KAPPA_EPS:
        return 0.0
    return (rw - v) / m


@_jit
def load_scales(vp, k, fz):
    """Load-dependence factors (lambda_D, lambda_B) of the tyre curve at axle load ``fz``
    [N], eq. (1.6b); (1, 1) for a load-independent tyre.

    ``mu(kappa; F_z) = lambda_D mu_0(lambda_B kappa)`` with ``mu_0`` the curve at the
    nominal load, ``lambda_D = 1 + p_Dx2 df_z`` and
    ``lambda_B = (1 + (p_Kx2 / p_Kx1) df_z) exp(p_Kx3 df_z) / lambda_D``,
    ``df_z = (F_z - F_z0) / F_z0``; both floored at 0.05.
    """
    if vp[k, P_LOAD_DEP] < 0.5:
        return 1.0, 1.0
    fz0 = vp[k, P_FZ_NOM]
    dfz = (fz - fz0) / fz0
    lam_d = 1.0 + vp[k, P_PDX2] * dfz
    if lam_d < _SCALE_MIN:
        lam_d = _SCALE_MIN
    lam_b = (1.0 + vp[k, P_PKX2R] * dfz) * math.exp(vp[k, P_PKX3] * dfz) / lam_d
    if lam_b < _SCALE_MIN:
        lam_b = _SCALE_MIN
    return lam_d, lam_b


@_jit
def tyre_mu(vp, k, kappa, lam_d, lam_b):
    """mu(kappa; F_z) and d mu / d kappa at the load factors of eq. (1.6b).

    The table (1.6a) when the tyre is load-independent (exactly the same arithmetic);
    else ``lambda_D mu_0(lambda_B kappa)``, from the table while |lambda_B kappa| <= 1
    and from the formula (1.6) beyond.
    """
    if lam_d == 1.0 and lam_b == 1.0:
        return mf_table(vp, k, kappa)
    x = lam_b * kappa
    if -1.0 <= x <= 1.0:
        mu, dmu = mf_table(vp, k, x)
    else:
        mu, dmu = magic_formula(x, vp[k, P_MF_B], vp[k, P_MF_C], vp[k, P_MF_D], vp[k, P_MF_E])
    return lam_d * mu, lam_d * lam_b * dmu


@_jit
def pac_mu(vp, k, kappa, fz):
    """F_x0 / F_z and its slope in kappa, the PAC2002 / MF-Tyre 5.2 longitudinal force in
    pure slip at axle load ``fz`` [N], eq. (1.6c) (Pacejka, Tyre and Vehicle Dynamics, 2nd
    ed., sec. 4.3.2, eqs. 4.E9-4.E18, at zero camber and no turn slip).

    ``kappa_x = kappa + S_Hx``, ``S_Hx = p_Hx1 + p_Hx2 df_z``; ``C_x = p_Cx1``;
    ``mu_x = p_Dx1 + p_Dx2 df_z``; ``E_x = (p_Ex1 + p_Ex2 df_z + p_Ex3 df_z^2)
    (1 - p_Ex4 sgn kappa_x) <= 1``; ``K_x / F_z = (p_Kx1 + p_Kx2 df_z) exp(p_Kx3 df_z)``;
    ``B_x = K_x / (C_x D_x)``; ``S_Vx / F_z = p_Vx1 + p_Vx2 df_z``;
    ``F_x0 / F_z = mu_x sin(C_x atan(B_x kappa_x - E_x (B_x kappa_x - atan(B_x kappa_x))))
    + S_Vx / F_z``, the scaling factors lambda folded into the columns ``P_P*X*``.
    """
    fz0 = vp[k, P_PAC_FZ0]
    dfz = (fz - fz0) / fz0
    kx = kappa + vp[k, P_PHX1] + vp[k, P_PHX2] * dfz
    c = vp[k, P_PCX]
    mux = vp[k, P_PDX1] + vp[k, P_PDX2] * dfz
    lo = _SCALE_MIN * vp[k, P_PDX1]
    if mux < lo:  # as lambda_D of (1.6b); never reached where check_load_dependence passed
        mux = lo
    sgn = 1.0 if kx > 0.0 else (-1.0 if kx < 0.0 else 0.0)
    e = (vp[k, P_PEX1] + vp[k, P_PEX2] * dfz + vp[k, P_PEX3] * dfz * dfz) * (
        1.0 - vp[k, P_PEX4] * sgn
    )
    if e > 1.0:
        e = 1.0
    kk = (vp[k, P_PKX1] + vp[k, P_PKX2] * dfz) * math.exp(vp[k, P_PKX3] * dfz)
    klo = _SCALE_MIN * vp[k, P_PKX1]
    if kk < klo:
        kk = klo
    mu, dmu = magic_formula(kx, kk / (c * mux), c, mux, e)
    return mu + vp[k, P_PVX1] + vp[k, P_PVX2] * dfz, dmu


# ----------------------------------------------- the block step's per-lane tyre pieces
# (scalars in, scalars out, selects only: LLVM inlines them into the block's lane loops
# and vectorizes those; the same arithmetic as load_scales and tyre_mu above)
@_jit
def scales(fz, fz0, p_dx2, p_kx2r, p_kx3):
    """Load factors (lambda_D, lambda_B) of (1.6b) at load ``fz`` [N] (the arithmetic of
    :func:`load_scales` for a load-dependent tyre, without the row)."""
    dfz = (fz - fz0) / fz0
    lam_d = 1.0 + p_dx2 * dfz
    lam_d = _SCALE_MIN if lam_d < _SCALE_MIN else lam_d
    lam_b = (1.0 + p_kx2r * dfz) * math.exp(p_kx3 * dfz) / lam_d
    lam_b = _SCALE_MIN if lam_b < _SCALE_MIN else lam_b
    return lam_d, lam_b


@_jit
def table_arg(kappa, lam_d, lam_b, pac):
    """The table argument (1.6a) of an axle at slip ``kappa``: (position t in its interval,
    the interval as a float, the argument x (its sign gives mu's sign), the curve: 0 the
    table, 1 the formula (1.6) beyond it, 2 PAC2002 (1.6c) when ``pac``).

    The interval is int(|x| N_TAB) below N_TAB, N_TAB - 1 above (and for nan: in bounds,
    never used), so a gather from it reads inside the table."""
    one = (lam_d == 1.0) & (lam_b == 1.0)
    x = kappa if one else lam_b * kappa
    s = x if x >= 0.0 else -x
    u = s * N_TAB
    jj = np.int64(u if u < N_TAB - 1.0 else N_TAB - 1.0)
    inside = (-1.0 <= x) & (x <= 1.0)
    mode = 2.0 if pac else (0.0 if (one | inside) else 1.0)
    return u - jj, float(jj), x, mode


@_jit
def axle_mu(x, t, y0, m0, y1, m1, mode, mu_s, dmu_s, lam_d, lam_b):
    """mu, d mu / d kappa of one axle from its table interval (:func:`table_arg` and the
    gathered nodes ``y0, m0, y1, m1``): the table (1.6a) times the load factors (1.6b),
    or ``mu_s, dmu_s`` (evaluated beforehand) of the formula (1.6) beyond it (mode 1) or
    of PAC2002 (1.6c) (mode 2)."""
    mu, dmu = hermite(x, t, y0, m0, y1, m1)
    mu = mu_s if mode > 0.5 else mu
    dmu = dmu_s if mode > 0.5 else dmu
    pac = mode > 1.5
    return (mu if pac else lam_d * mu), (dmu if pac else lam_d * lam_b * dmu)
