"""Warning-delivery models as interchangeable parts (paper Sec. 3).

Each model draws *when* each follower receives the infrastructure warning
(:meth:`DeliveryModel.draw_warned`); :func:`v2xsafety.comm.delivery.sample_delivery`
then applies the parts every model shares (base station in range, handover misses,
the drivers' reaction along the string).  Built-ins: NC (:mod:`.nc`, no
infrastructure), V2I (:mod:`.v2i`, LTE through an M/M/1 FIFO queue) and SV2I
(:mod:`.sv2i`, a 5G slice with uniform latency) and TRACE (:mod:`.trace`, measured
end-to-end delays from a file).  Add one with
:func:`register_delivery_model` (see docs/model.md, "Delivery models as parts"); a
model may own a scenario section (``DeliveryModel.params``) and sees only that and
``[comm]``, never the whole scenario.
"""

from v2xsafety.comm.models.base import CellLoad, DelayComponent, DeliveryModel
from v2xsafety.comm.models.registry import (
    delivery_model,
    model_sections,
    register_delivery_model,
    scheme_colour,
    scheme_names,
    unregister_delivery_model,
)

__all__ = [
    "CellLoad",
    "DelayComponent",
    "DeliveryModel",
    "delivery_model",
    "model_sections",
    "register_delivery_model",
    "scheme_colour",
    "scheme_names",
    "unregister_delivery_model",
]
