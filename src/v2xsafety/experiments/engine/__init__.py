"""The scenario engine: the time loop of a platoon braking for a danger.

This package is the engine's stepping, and only that.  The parts it steps are elsewhere,
one obvious file each: the control law (:mod:`v2xsafety.control.laws`: ``consensus``,
``acc``, ``cacc`` or a user's), the lead's behaviour (:mod:`v2xsafety.scenario.lead`),
the warning's delivery (:mod:`v2xsafety.comm`, drawn before the loop into the steps at
which each follower is informed and warned) and the vehicles
(:mod:`v2xsafety.vehicle.kernels`, one packed parameter row per distinct vehicle).

One scenario is a string of N vehicles; vehicle 0 (the lead) faces the danger and
follows its program; each follower learns of the danger when the warning reaches it
(after the delay of the scheme) and from then on follows its control law with the
event-triggered add-on (eq. (4)), whose output, through the actuator limits
(:func:`limit_request`), is the *requested* acceleration fed to the vehicle's low-level
controller, brakes, ABS and tyres.  The time loop is one numba kernel over a batch of
independent scenarios, stepped in blocks of ``BS`` (docs/model.md, "The engine's block
layout"), the blocks shared out over threads; no cross-scenario reductions, so results
do not depend on batch size, block boundaries, order or thread count.

The package, one concern a module (every name importable from here):

* :mod:`.layout`: the metric columns, trace channels and configuration row (``M_*``,
  ``C_*``) the kernel and its Python shell share;
* :mod:`.callback`: the vehicle's block step and the control law as C callbacks, and
  views without reference counts;
* :mod:`.lanes`: the steps on a block's lanes (the contact test, the per-step metrics,
  impacts, trace samples, a lane's end, set-up and final metrics);
* :mod:`.loop`: the time loop (:func:`kernel`), one cached kernel for every law;
* :mod:`.batch`: the batch's Python side (:func:`run_kernel`): arrays in, the blocks
  shared out over threads, arrays out.

Semantics (docs/assumptions.md, "Controller and scenario"):

* errors against the leader-defined desired trajectory, eq. (1):
  ``p^i = x_i - x_0 + i d + h (v_1 + ... + v_i)`` and ``v^i = v_i - v_0`` (``d`` the
  standstill spacing, ``h`` the optional time headway, 0 by default,
  centre of gravity to centre of gravity), so ``p^0 = v^0 = 0``;
* before the danger the followers are under their law with theta = 0 against the
  cruising lead; from the danger until it is informed (controller step
  ``k_danger + r``, r = ceil(delay / T_s)) a follower holds its speed (requested
  acceleration 0): it does not know of the danger yet (sensor-based laws, ACC and
  CACC, keep running: ``ControlLaw.acts_before_informed``);
* from the warning on, the follower is under eq. (4) with ``theta^i = 1`` if the
  scheme delivers a warning (V2I, SV2I) and ``theta^i = 0`` under NC, where only
  the predecessor's brake status is seen (Sec. 3.1: no add-on);
* the controller is sampled every ``T_s`` and its output held (zero-order hold);
* once an informed vehicle stands still it holds its brakes (the trigger has
  done its work, Sec. 2.2: "until the vehicle is at complete standstill"), and keeps
  holding them if an impact pushes it on (a post-collision brake, docs/assumptions.md,
  "Standstill"); it counts as *stopped* only while it stands still: a push clears the
  flag, and ``stop_time_s`` / ``stopping_distance_m`` are those of its last standstill
  (null when it moves at the end);
* the loop ends early only when no vehicle can move again: every vehicle holds its
  brakes standing still (the lead's program is over: it holds only after
  ``lead_hold_after_s``) and no contact is pending (no overlap left to resolve);
* vehicles that touch collide (``[contact]``, :mod:`v2xsafety.vehicle.contact`, eq.
  (C.2)): a momentum-conserving impulse with restitution and no overlap, so pile-ups are
  physical; with ``contact.enabled = false`` the bodies pass through each other, as the
  paper's crossing position trajectories do.
"""

from __future__ import annotations

from v2xsafety.experiments.engine.batch import (  # noqa: F401  (re-exported)
    _run_blocks,
    guided_chunks,
    init_rows,
    run_kernel,
)
from v2xsafety.experiments.engine.callback import (  # noqa: F401  (re-exported)
    _call_law,
    _call_step,
    _law_address,
    _plane,
    _row,
    _step_address,
    block_step_cfunc,
    law_cfunc,
)
from v2xsafety.experiments.engine.lanes import limit_request  # noqa: F401
from v2xsafety.experiments.engine.layout import (  # noqa: F401  (re-exported)
    _PENDING_OVERLAP_M,
    _STOP_SPEED,
    C_ALWAYS,
    C_AMAX,
    C_BONLY,
    C_CONTACT,
    C_D,
    C_DT,
    C_EVERY,
    C_H,
    C_IMPV,
    C_LGAIN,
    C_LHOLD,
    C_LKIND,
    C_LSTART,
    C_NCTRL,
    C_NOISE,
    C_REST,
    C_SUB,
    CFG,
    DERIVED_METRICS,
    KERNEL_METRICS,
    M_ABS,
    M_COLL,
    M_DECEL,
    M_DELAY,
    M_DVIMP,
    M_FINGAP,
    M_MINGAP,
    M_NIMP,
    M_REQ,
    M_SDIST,
    M_SLIPF,
    M_SLIPR,
    M_STOPPED,
    M_TBRAKE,
    M_TCOLL,
    M_TCROSS,
    M_TSTOP,
    M_VIMP,
    METRICS,
    NCFG,
    NCH,
    NM,
    SLIP_MIN_SPEED,
    TRACE_CHANNELS,
)
from v2xsafety.experiments.engine.loop import kernel  # noqa: F401

# The vehicle kernel's block step, imported by the engine in one place (issue 20): BS
# lanes per block, NPL scalar parameter columns per lane, lane_params, init_lanes,
# step_block.
from v2xsafety.vehicle.kernels import BS, NPL, init_lanes, lane_params, step_block  # noqa: F401

__all__ = [
    "METRICS",
    "KERNEL_METRICS",
    "DERIVED_METRICS",
    "TRACE_CHANNELS",
    "init_rows",
    "run_kernel",
    "limit_request",
    "kernel",
    "block_step_cfunc",
    "law_cfunc",
    "CFG",
]
