"""The registry of warning-delivery models: the values ``comm.scheme`` may take.

The built-ins NC, V2I, SV2I and TRACE are registered first, in that order; their modules
(and numba kernels) load only when a model is first asked for, so listing the names
(the CLI's choices, validating ``comm.scheme``) stays cheap.
"""

from __future__ import annotations

import importlib

from v2xsafety.comm.models.base import DeliveryModel
from v2xsafety.errors import InputError

__all__ = [
    "register_delivery_model",
    "unregister_delivery_model",
    "delivery_model",
    "scheme_names",
    "scheme_colour",
    "model_sections",
]

BUILTIN = ("NC", "V2I", "SV2I", "TRACE")

# lower-case name -> the model, or "module:attribute" of a built-in not loaded yet
_models: dict[str, DeliveryModel | str] = {
    "nc": "v2xsafety.comm.models.nc:NC",
    "v2i": "v2xsafety.comm.models.v2i:V2I",
    "sv2i": "v2xsafety.comm.models.sv2i:SV2I",
    "trace": "v2xsafety.comm.models.trace:TRACE",
}
_canonical: dict[str, str] = {"nc": "NC", "v2i": "V2I", "sv2i": "SV2I", "trace": "TRACE"}


def register_delivery_model(model: DeliveryModel, *, replace: bool = False) -> DeliveryModel:
    """Make ``model`` a value of ``comm.scheme`` and of every ``--scheme`` option.

    Parameters
    ----------
    model : DeliveryModel
        The model; its ``name`` (compared in any letter case) identifies it, and the
        spelling given is the canonical one.
    replace : bool, optional
        Replace a model already registered under the same name (default False: an
        error).  The replacement keeps the original's place in :func:`scheme_names`.

    Returns
    -------
    DeliveryModel
        ``model``, so that the call can decorate an instance's creation.

    Raises
    ------
    InputError
        ``model`` is not a :class:`DeliveryModel`, its name is empty or not a plain
        word, or the name is taken and ``replace`` is false.

    Examples
    --------
    >>> import numpy as np
    >>> from v2xsafety.comm.models import DeliveryModel, register_delivery_model
    >>> class Fixed(DeliveryModel):
    ...     def draw_warned(self, comm, seed, runs, n_followers, **load):
    ...         return np.full((runs.size, n_followers), 0.05)
    >>> register_delivery_model(Fixed("FIXED50", "tab:purple", "every follower at 50 ms"))
    ... # doctest: +SKIP
    """
    if not isinstance(model, DeliveryModel):
        raise InputError(
            f"delivery model {model!r} is not a DeliveryModel (v2xsafety.comm.models.base)"
        )
    name = model.name
    if not isinstance(name, str) or not name or not all(c.isalnum() or c in "_-" for c in name):
        raise InputError(
            f"delivery model name {name!r} is not allowed: letters, digits, '_' and '-' only"
        )
    if model.params is not None and not getattr(model.params, "section", ""):
        raise InputError(
            f"delivery model {name!r}: its params class needs a section name of its own"
        )
    low = name.lower()
    if low in _models and not replace:
        raise InputError(
            f"comm.scheme = {name!r} is registered already (as {_canonical[low]!r}): "
            "pass replace=True to replace it"
        )
    _models[low] = model
    _canonical[low] = name
    return model


def unregister_delivery_model(name: str) -> None:
    """Remove the user model registered under ``name`` (any letter case).

    Raises
    ------
    InputError
        ``name`` is a built-in (NC, V2I, SV2I, TRACE: replace it instead) or not registered.
    """
    low = name.lower() if isinstance(name, str) else None
    if low in {b.lower() for b in BUILTIN}:
        raise InputError(
            f"comm.scheme = {name!r} is a built-in delivery model: it can be replaced "
            "(replace=True), not removed"
        )
    delivery_model(name)  # InputError naming comm.scheme when unknown
    del _models[low]
    del _canonical[low]


def scheme_names() -> tuple[str, ...]:
    """Names of the registered models in registration order (NC, V2I, SV2I, TRACE first).

    A model need not be registered to run: :func:`~v2xsafety.experiments.simulate_platoon`
    takes the model itself (``scheme=model``)."""
    return tuple(_canonical.values())


def delivery_model(name: str) -> DeliveryModel:
    """The model registered under ``name`` (any letter case).

    Raises
    ------
    InputError
        No model has that name; the message names ``comm.scheme`` and lists the choices.
    """
    low = name.lower() if isinstance(name, str) else None
    if low not in _models:
        raise InputError(
            f"comm.scheme = {name!r} is not allowed: choose one of {', '.join(scheme_names())}"
        )
    m = _models[low]
    if isinstance(m, str):
        module, attr = m.split(":")
        m = getattr(importlib.import_module(module), attr)
        _models[low] = m
    return m


def scheme_colour(name: str) -> str:
    """The matplotlib colour of the scheme ``name`` (any letter case)."""
    return delivery_model(name).colour


def model_sections() -> dict[str, type]:
    """Scenario sections owned by registered delivery models: section name -> Params class.

    Only models registered as objects can own one (the built-ins read ``[comm]`` and are
    not loaded to list their names).
    """
    return {
        m.params.section: m.params
        for m in _models.values()
        if not isinstance(m, str) and m.params is not None
    }
