"""Warning delivery (paper Sec. 3): NC, V2I over an LTE FIFO queue, SV2I over a 5G slice."""

from v2xsafety.comm.delivery import (
    STREAM_HANDOVER,
    WarningDelivery,
    sample_delivery,
    sample_first_delays,
    sample_warning_delays,
)
from v2xsafety.comm.denm import WarningMessage, make_warning
from v2xsafety.comm.params import SCHEMES, CommParams
from v2xsafety.comm.queueing import (
    QueueSample,
    mm1_sojourn_cdf,
    sample_mm1,
    sample_slotted,
    slotted_constants,
    slotted_stationary_pmf,
)
from v2xsafety.comm.timing import reception_step, reception_steps

__all__ = [
    "SCHEMES",
    "STREAM_HANDOVER",
    "CommParams",
    "QueueSample",
    "WarningDelivery",
    "WarningMessage",
    "make_warning",
    "mm1_sojourn_cdf",
    "reception_step",
    "reception_steps",
    "sample_delivery",
    "sample_first_delays",
    "sample_mm1",
    "sample_slotted",
    "sample_warning_delays",
    "slotted_constants",
    "slotted_stationary_pmf",
]
