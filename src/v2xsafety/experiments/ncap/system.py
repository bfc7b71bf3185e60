"""What the vehicle under test has: the AEB function, a human driver, the V2X warning.

A *system* (``--systems``) is a ``+``-joined set of: ``AEB`` (the function), ``DRIVER``
(a human driver who reacts to brake lights, the FCW and the warning: the driver-assisted
variant, only under this name) and a delivery model (``V2I``, ``SV2I``, ``TRACE``, ...:
the V2X warning).  ``NC`` is none of them.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

from v2xsafety.errors import InputError

__all__ = ["System", "parse_systems"]


@dataclass(frozen=True)
class System:
    """What the VUT has: the AEB function, a human driver, the warning's delivery model."""

    name: str
    aeb: bool
    scheme: str  #: "NC": no warning
    driver: bool = False  #: a human driver (the driver-assisted variant)

    @property
    def warned(self) -> bool:
        """Whether a V2X warning is sent."""
        return self.scheme != "NC"

    @property
    def random(self) -> bool:
        """Whether the runs differ (a warning's delay can be random)."""
        return self.warned

    def without_warning(self) -> System:
        """The same vehicle without the V2X warning."""
        return replace(self, name=self.name + "-nowarning", scheme="NC")


def parse_systems(text: str) -> list[System]:
    """``"NC,AEB,AEB+V2I,AEB+DRIVER"`` -> systems (a scheme: any registered delivery model).

    Raises
    ------
    InputError
        An empty list or an unknown system (names ``--systems``).
    """
    from v2xsafety.comm.models import scheme_names

    canon = {s.lower(): s for s in scheme_names()}
    out: list[System] = []
    for item in [s.strip() for s in str(text).split(",") if s.strip()]:
        parts = [p.strip().lower() for p in item.split("+")]
        aeb = "aeb" in parts
        driver = "driver" in parts
        rest = [p for p in parts if p not in ("aeb", "driver")]
        if (
            len(rest) > 1
            or (rest and rest[0] not in canon)
            or parts.count("aeb") > 1
            or parts.count("driver") > 1
            or (rest == ["nc"] and len(parts) > 1)
        ):
            raise InputError(
                f"--systems entry {item!r} is not a system: use NC, or AEB, DRIVER and a "
                f"scheme joined by '+' (e.g. AEB+V2I), a scheme one of {', '.join(scheme_names())}"
            )
        scheme = canon[rest[0]] if rest else "NC"
        tokens = (["AEB"] if aeb else []) + (["DRIVER"] if driver else [])
        tokens += [] if scheme == "NC" else [scheme]
        out.append(System("+".join(tokens) or "NC", aeb, scheme, driver))
    if not out:
        raise InputError("--systems is empty: give e.g. NC,AEB,AEB+V2I,AEB+SV2I")
    return out
