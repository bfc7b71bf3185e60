"""Reading an MF-Tyre / PAC2002 tyre property file (``.tir``): the longitudinal pure-slip
coefficients the model uses, eq. (1.6c) of docs/model.md, checked before use.

The file's I/O and checks live here; :class:`v2xsafety.vehicle.params.TyreParams`
(``tyre.tir_file``) asks for them.  Every name is also importable from
:mod:`v2xsafety.vehicle.params`, where it was first written.
"""

from __future__ import annotations

import os
import stat

from v2xsafety.errors import InputError

#: [LONGITUDINAL_COEFFICIENTS] of PAC2002 / MF-Tyre 5.2 the model uses, eq. (1.6c)
TIR_USED = (
    "PCX1", "PDX1", "PDX2", "PEX1", "PEX2", "PEX3", "PEX4", "PKX1", "PKX2", "PKX3", "PHX1",
    "PHX2", "PVX1", "PVX2",
)  # fmt: skip
#: Longitudinal coefficients that act only with camber (PDX3: gamma^2) or a slip angle (the
#: combined-slip R*X: G_x,alpha = 1 at alpha = 0): exactly neutral in straight-line braking
TIR_NEUTRAL = ("PDX3", "RBX1", "RBX2", "RBX3", "RCX1", "REX1", "REX2", "RHX1")
#: [SCALING_COEFFICIENTS] of the longitudinal pure-slip force the model uses (default 1)
TIR_SCALING_USED = ("LFZO", "LCX", "LMUX", "LEX", "LKX", "LHX", "LVX")
#: Scaling factors that would change the force but the model cannot use (refused unless
#: neutral): LMUV (speed decay of friction, MF 6.1) is neutral at 0
TIR_SCALING_REFUSED = {"LMUV": 0.0}


def read_tir(path: str) -> dict[str, float]:
    """The longitudinal pure-slip coefficients of an MF-Tyre / PAC2002 property file
    (``.tir``), eq. (1.6c).

    Reads ``[VERTICAL]`` FNOMIN, every pure-slip coefficient of
    ``[LONGITUDINAL_COEFFICIENTS]`` (:data:`TIR_USED`: PCX1, PDX1, PEX1, PKX1 required, the
    rest 0 when missing) and the scaling factors :data:`TIR_SCALING_USED` of
    ``[SCALING_COEFFICIENTS]`` (1 when missing).  A nonzero longitudinal coefficient the
    model cannot use is refused, naming it: the relaxation lengths PTX1-3 when ``[MODEL]
    USE_MODE`` >= 10 switches relaxation on (the model has none; below 10 the file's own
    switch leaves them inactive), and any other key but the straight-line-neutral
    :data:`TIR_NEUTRAL`; so is a USE_MODE without longitudinal force (0, 2) and a nonzero
    LMUV.

    Returns
    -------
    dict
        The nominal-load braking curve of (1.6) ``b = K_x0 / (C D)``, ``c = PCX1 LCX``,
        ``d = PDX1 LMUX``, ``e = min(1, (PEX1 + PEX4 PEX1) LEX)`` (E of braking, kappa < 0),
        the load dependence of (1.6b) ``p_dx2 = PDX2 / PDX1``, ``p_kx2 = PKX2 LKX``,
        ``p_kx3 = PKX3``, ``nominal_load_n = FNOMIN LFZO`` (the ABS's and traction
        control's estimates), and the full set ``pac_<name>`` of (1.6c) with the scaling
        factors folded in (``pac_pdx1 = PDX1 LMUX``, ``pac_pvx1 = PVX1 LVX LMUX``, ...).

    Raises
    ------
    InputError
        The file is missing, lacks a required coefficient or holds one the model cannot
        use (naming ``tyre.tir_file`` and the coefficient).
    """
    return dict(_read_tir_cached(path))


_TIR_CACHE: dict[str, tuple[tuple[str, float], ...]] = {}
MAX_TIR_BYTES = 10 * 2**20  #: [B] larger tyre property files are refused before they are read
_LON = "LONGITUDINAL_COEFFICIENTS"
_SCA = "SCALING_COEFFICIENTS"
_REQUIRED = ("PCX1", "PDX1", "PEX1", "PKX1")


def _read_tir_cached(path: str) -> tuple[tuple[str, float], ...]:
    """:func:`read_tir` as (name, value) pairs, read, checked and converted once per path."""
    if path in _TIR_CACHE:
        return _TIR_CACHE[path]
    vals = _parse_tir(_read_bounded(path))
    get = _Getter(path, vals)
    use_mode = _check_use_mode(path, get)
    _refuse_unusable(path, vals, get, use_mode)
    out = _coefficients(path, get)
    _TIR_CACHE[path] = out
    return out


def _read_bounded(path: str) -> str:
    """The text of the regular file ``path`` (at most :data:`MAX_TIR_BYTES`)."""
    try:
        if not stat.S_ISREG(os.stat(path).st_mode):  # a device or pipe: never read
            raise InputError(f"tyre.tir_file = {path!r} is not a regular file")
        with open(path, "rb") as fh:  # bounded, like the scenario file
            raw = fh.read(MAX_TIR_BYTES + 1)
    except OSError as exc:
        raise InputError(f"tyre.tir_file = {path!r} cannot be read: {exc.strerror}") from None
    if len(raw) > MAX_TIR_BYTES:
        raise InputError(
            f"tyre.tir_file = {path!r} is larger than {MAX_TIR_BYTES} bytes: not a .tir file"
        )
    return raw.decode("utf-8", errors="replace")


def _parse_tir(text: str) -> dict[tuple[str, str], float]:
    """(SECTION, KEY) -> value of every numeric ``KEY = value`` line (comments ``$ ! #``)."""
    section = ""
    vals: dict[tuple[str, str], float] = {}
    for raw in text.splitlines():
        line = raw.split("$", 1)[0].strip()
        if not line or line.startswith(("!", "#")):
            continue
        if line.startswith("["):
            section = line.strip("[] ").upper()
            continue
        if "=" in line:
            key, val = (t.strip() for t in line.split("=", 1))
            try:
                vals[(section, key.upper())] = float(val.strip("'\""))
            except ValueError:
                continue
    return vals


class _Getter:
    """``get(section, key, default)``: a parsed value; InputError when missing without a
    default."""

    def __init__(self, path: str, vals: dict[tuple[str, str], float]) -> None:
        self.path, self.vals = path, vals

    def __call__(self, sec: str, key: str, default: float | None = None) -> float:
        if (sec, key) in self.vals:
            return self.vals[(sec, key)]
        if default is None:
            raise InputError(
                f"tyre.tir_file = {self.path!r} has no {key} in [{sec}]: the longitudinal "
                "Magic Formula needs FNOMIN, PCX1, PDX1, PEX1 and PKX1"
            )
        return default


def _check_use_mode(path: str, get: _Getter) -> int:
    """[MODEL] USE_MODE (MF-Tyre 5.2): |mode| % 10 in 1, 3, 4 computes Fx, + 10 adds the
    relaxation lengths PTX1-3; without it those are inactive by the file's own switch."""
    use_mode = int(get("MODEL", "USE_MODE", 4.0))
    if abs(use_mode) % 10 not in (1, 3, 4):
        raise InputError(
            f"tyre.tir_file = {path!r}: USE_MODE = {use_mode} computes no longitudinal "
            "force; allowed 1, 3 or 4 (MF-Tyre 5.2)"
        )
    return use_mode


def _refuse_unusable(path: str, vals, get: _Getter, use_mode: int) -> None:
    """InputError naming every nonzero coefficient (or non-neutral scaling) the model
    cannot use."""
    relax = abs(use_mode) >= 10
    unusable = sorted(
        key for (sec, key), v in vals.items()
        if sec == _LON and key not in TIR_USED and key not in TIR_NEUTRAL and v != 0.0
        and (relax or key not in ("PTX1", "PTX2", "PTX3"))
    )  # fmt: skip
    unusable += sorted(
        key for key, neutral in TIR_SCALING_REFUSED.items() if get(_SCA, key, neutral) != neutral
    )
    if not unusable:
        return
    why = (
        f" (PTX1-3 with USE_MODE = {use_mode}: the model has no slip relaxation; "
        "USE_MODE < 10 is the steady-state tyre)"
        if any(u.startswith("PTX") for u in unusable)
        else ""
    )
    raise InputError(
        f"tyre.tir_file = {path!r}: {', '.join(unusable)} cannot be used by the "
        f"longitudinal model{why}; allowed nonzero: {', '.join(TIR_USED)} (and "
        f"{', '.join(TIR_NEUTRAL)}, neutral in straight-line braking); set the others "
        "to 0 in a copy of the file"
    )


def _coefficients(path: str, get: _Getter) -> tuple[tuple[str, float], ...]:
    """The used coefficients with the scaling folded in (see :func:`read_tir`), checked."""
    p = {key: get(_LON, key, None if key in _REQUIRED else 0.0) for key in TIR_USED}
    lam = {key: get(_SCA, key, 1.0) for key in TIR_SCALING_USED}
    fnom = get("VERTICAL", "FNOMIN")
    bad_lam = [f"{key} = {v}" for key, v in lam.items() if key != "LHX" and key != "LVX"
               and not v > 0.0]  # fmt: skip
    if bad_lam:
        raise InputError(
            f"tyre.tir_file = {path!r}: {', '.join(bad_lam)}: the scaling factors LFZO, LCX, "
            "LMUX, LEX and LKX must be positive"
        )
    cx = p["PCX1"] * lam["LCX"]
    dx = p["PDX1"] * lam["LMUX"]
    kx = p["PKX1"] * lam["LKX"]
    if not (cx > 0.0 and dx > 0.0 and kx > 0.0 and fnom > 0.0):
        raise InputError(
            f"tyre.tir_file = {path!r}: PCX1, PDX1, PKX1 and FNOMIN must be positive "
            f"(PCX1 = {p['PCX1']}, PDX1 = {p['PDX1']}, PKX1 = {p['PKX1']}, FNOMIN = {fnom})"
        )
    e_brake = min(1.0, p["PEX1"] * (1.0 + p["PEX4"]) * lam["LEX"])
    return (
        ("b", kx / (cx * dx)),
        ("c", cx),
        ("d", dx),
        ("e", e_brake),
        ("p_dx2", p["PDX2"] / p["PDX1"]),
        ("p_kx2", p["PKX2"] * lam["LKX"]),
        ("p_kx3", p["PKX3"]),
        ("nominal_load_n", fnom * lam["LFZO"]),
        ("pac_pcx1", cx),
        ("pac_pdx1", dx),
        ("pac_pdx2", p["PDX2"] * lam["LMUX"]),
        ("pac_pex1", p["PEX1"] * lam["LEX"]),
        ("pac_pex2", p["PEX2"] * lam["LEX"]),
        ("pac_pex3", p["PEX3"] * lam["LEX"]),
        ("pac_pex4", p["PEX4"]),
        ("pac_pkx1", kx),
        ("pac_pkx2", p["PKX2"] * lam["LKX"]),
        ("pac_pkx3", p["PKX3"]),
        ("pac_phx1", p["PHX1"] * lam["LHX"]),
        ("pac_phx2", p["PHX2"] * lam["LHX"]),
        ("pac_pvx1", p["PVX1"] * lam["LVX"] * lam["LMUX"]),
        ("pac_pvx2", p["PVX2"] * lam["LVX"] * lam["LMUX"]),
    )
