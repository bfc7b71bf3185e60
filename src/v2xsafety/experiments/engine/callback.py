"""The engine's glue to compiled code: views without reference counts, and the vehicle's
block step behind a C function pointer.

* :func:`_row` and :func:`_plane` are ``a[i]`` of a C array, :func:`_view` the whole
  array, :func:`_c_array` a callback's pointer argument as an array, each a view that
  carries no reference count (numba's views increment and decrement their parent's
  count atomically, several times the engine's own work per lane).
* :func:`block_step_cfunc` compiles a block step (the signature of
  :func:`v2xsafety.vehicle.block.step_prepared`: the block's arrays, its work array
  prepared once per run by :func:`~v2xsafety.vehicle.block.prepare_lanes`, and the
  block's feature flags) as a C callback, and :func:`_call_step` calls it through its
  address from inside a kernel: the engine's compiled code holds no copy of the vehicle
  step.
* :func:`law_cfunc` does the same for a control law (:func:`_call_law`), so one cached
  engine kernel serves every law and a user's plugin law compiles only its callback.
* :func:`contacts_cfunc` does it for the impacts of a block's lanes
  (:func:`.lanes.contacts`, inlined into it; :func:`_call_contacts`), compiled (or
  loaded from the cache) only when a run's bumpers first meet in the process: a batch
  without contact never compiles it (:func:`.batch._run_blocks` redoes the block that needed it).
"""

from __future__ import annotations

import inspect

import numpy as np
from llvmlite import ir
from numba import cfunc, types
from numba.core import cgutils
from numba.extending import intrinsic
from numba.np.arrayobj import populate_array

from v2xsafety.control.laws._dispatch import BUILTIN_LAWS
from v2xsafety.experiments.engine.lanes import contacts
from v2xsafety.experiments.engine.layout import NACC
from v2xsafety.vehicle import kernels as vk
from v2xsafety.vehicle.kernels import BS, NPL, NW, step_prepared, step_prepared_lite

__all__ = ["block_step_cfunc", "contacts_cfunc", "law_cfunc"]


def _sub_view(ndim):
    """An intrinsic ``f(a, i)``: ``a[i]`` of an ``ndim``-D C array as a C view of one
    dimension less without a reference count (no meminfo, no parent), built in place:
    one struct, no ``carray`` (each of whose typed variants numba compiles on a cold
    start)."""

    @intrinsic
    def sub(typingctx, arr, i):
        if not (isinstance(arr, types.Array) and arr.layout == "C" and arr.ndim == ndim):
            return None
        if not isinstance(i, types.Integer):
            return None
        sig = types.Array(arr.dtype, ndim - 1, "C")(arr, i)

        def codegen(context, builder, signature, args):
            src = context.make_array(signature.args[0])(context, builder, args[0])
            shape = cgutils.unpack_tuple(builder, src.shape, ndim)
            strides = cgutils.unpack_tuple(builder, src.strides, ndim)
            idx = context.cast(builder, args[1], signature.args[1], types.intp)
            size = context.get_constant(types.intp, 1)
            for d in range(1, ndim):
                size = builder.mul(size, shape[d])
            out = context.make_array(signature.return_type)(context, builder)
            populate_array(out, data=builder.gep(src.data, [builder.mul(idx, size)]),
                           shape=shape[1:], strides=strides[1:], itemsize=src.itemsize,
                           meminfo=None)  # fmt: skip
            return out._getvalue()

        return sig, codegen

    return sub


@intrinsic
def _c_array(typingctx, ptr, shape, dtype):
    """``carray(ptr, shape, dtype)`` of a C callback's argument, built in place: the C array
    of ``shape`` (an int or a tuple of ints) and ``dtype`` (``float64``, ``int64``,
    ``bool_``) at ``ptr``, with no meminfo and no parent (as :func:`_sub_view`).  numba's
    ``carray`` compiles one implementation per dtype and ndim on a cold start (five in a
    Case 2 run); this is only a struct."""
    if not (isinstance(ptr, types.RawPointer) and isinstance(dtype, types.NumberClass)):
        return None
    if isinstance(shape, types.Integer):
        ndim = 1
    elif isinstance(shape, types.BaseTuple) and all(
        isinstance(t, types.Integer) for t in shape.types
    ):
        ndim = len(shape.types)
    else:
        return None
    sig = types.Array(dtype.instance_type, ndim, "C")(ptr, shape, dtype)

    def codegen(context, builder, signature, args):
        aryty = signature.return_type
        if ndim == 1 and isinstance(signature.args[1], types.Integer):
            dims = [context.cast(builder, args[1], signature.args[1], types.intp)]
        else:
            vals = cgutils.unpack_tuple(builder, args[1], ndim)
            tys = signature.args[1].types
            dims = [context.cast(builder, vals[d], tys[d], types.intp) for d in range(ndim)]
        itemsize = context.get_abi_sizeof(context.get_data_type(aryty.dtype))
        strides, acc = [], context.get_constant(types.intp, itemsize)
        for d in reversed(dims):  # C order: the last dimension's stride is the item's size
            strides.append(acc)
            acc = builder.mul(acc, d)
        strides.reverse()
        out = context.make_array(aryty)(context, builder)
        data = builder.bitcast(args[0], context.get_data_type(aryty.dtype).as_pointer())
        populate_array(out, data=data, shape=dims, strides=strides,
                       itemsize=context.get_constant(types.intp, itemsize),
                       meminfo=None)  # fmt: skip
        return out._getvalue()

    return sig, codegen


#: ``a[i]`` of a 2-D C array as a view without a reference count (numba's views
#: increment and decrement the parent's count atomically, several times the cost of the
#: engine's own work per lane); only for immediate use while ``a`` is alive.
_row = _sub_view(2)
#: ``a[i]`` of a 3-D C array as a 2-D view without a reference count (see _row).
_plane = _sub_view(3)


# The block step behind a C function pointer: the engine calls it through its address
# (an argument of the kernel), so the engine's compiled code holds no copy of the vehicle
# step (numba would link the step's IR into every caller and optimise it there again) and
# the engine's cache entries do not depend on the vehicle kernel's source.  The step is
# step_prepared: the engine prepares each vehicle's work array once per block (the
# internal steps of dt and the lags' shares, vehicle.block.prepare_lanes) and passes the
# block's feature flags, bit 0 a load-dependent tyre, bit 1 the Bosch cycle
# (vehicle.block.block_flags); the lane count is BS as a run-time int64 (a literal would
# be a type of its own), as the brake drivers, step_block and the row API pass theirs, so
# one compilation of the step serves all of them.
_STEP_C_SIG = types.void(
    types.voidptr, types.voidptr, types.voidptr, types.intp, types.intp, types.voidptr,
    types.voidptr, types.voidptr, types.voidptr, types.float64, types.intp,
)  # fmt: skip


_STEP_C_SRC = """
def _step_c(st, pl, vp, n_vp, n_cols, krow, a_req, live, ws, nmax, flags):
    step(carray(st, (NSL,), float64), carray(pl, (NPLL,), float64),
         carray(vp, (n_vp, n_cols), float64), carray(krow, (BS,), int64),
         carray(a_req, (BS,), float64), carray(live, (BS,), bool_),
         carray(ws, (NWL,), float64), int64(BS), nmax, (flags & 1) != 0, (flags & 2) != 0)
"""


def block_step_cfunc(step, cache=True):
    """``step`` (a block step with the signature of ``step_prepared``:
    ``(st, pl, vp, krow, a_req, live, ws, nl, nmax, any_ld, any_bosch)``, ``ws`` the
    work array ``prepare_lanes`` filled, NW * BS floats) as a C callback
    ``(st*, pl*, vp*, n_vp, n_cols, krow*, a_req*, live*, ws*, nmax, flags)`` for the
    engine (``nl`` is BS, an int64; ``flags`` bit 0 is ``any_ld``, bit 1 ``any_bosch``).

    The callback is compiled as if it were written in ``step``'s own source file, so
    numba keys its cache entry on that file (a change of the vehicle kernel recompiles
    it; numba checks only the file a function is written in), and it is named after
    ``step`` (``_step_c_step_prepared``, ``_step_c_step_prepared_lite``): numba's cache
    index is named by the function's file and name and keyed by its signature and
    bytecode, not by the globals it calls, so two callbacks of one name over two steps
    of one file would share one entry, and the one saved first would be loaded for both.
    """
    ns = {"__name__": step.py_func.__module__, "step": step, "carray": _c_array,
          "float64": np.float64, "int64": np.int64, "bool_": np.bool_, "NSL": vk.NS * BS,
          "NPLL": NPL * BS, "NWL": NW * BS, "BS": BS}  # fmt: skip
    name = f"_step_c_{step.py_func.__name__}"
    src = _STEP_C_SRC.replace("def _step_c(", f"def {name}(")
    exec(compile(src, inspect.getfile(step.py_func), "exec"), ns)
    return cfunc(_STEP_C_SIG, cache=cache)(ns[name])


@intrinsic
def _call_step(typingctx, addr, st, pl, vp, krow, a_req, live, ws, nmax, flags):
    """Call the block step at address ``addr`` (:func:`block_step_cfunc`) on these arrays
    (``ws``: the work array ``prepare_lanes`` filled for this block and vehicle, NW * BS
    floats; ``nmax`` its result; ``flags`` the block's feature flags)."""
    if not isinstance(addr, types.Integer):
        return None
    sig = types.void(addr, st, pl, vp, krow, a_req, live, ws, nmax, flags)

    def codegen(context, builder, signature, args):
        a = signature.args
        vp_ = context.make_array(a[3])(context, builder, args[3])
        i8p = ir.IntType(8).as_pointer()
        i64 = ir.IntType(64)

        def ptr(k):
            ary = context.make_array(a[k])(context, builder, args[k])
            return builder.bitcast(ary.data, i8p)

        fnty = ir.FunctionType(
            ir.VoidType(), [i8p, i8p, i8p, i64, i64, i8p, i8p, i8p, i8p, ir.DoubleType(), i64]
        )
        fn = builder.inttoptr(args[0], fnty.as_pointer())
        nmax_ = context.cast(builder, args[8], a[8], types.float64)
        flags_ = context.cast(builder, args[9], a[9], types.intp)
        builder.call(
            fn,
            [ptr(1), ptr(2), builder.bitcast(vp_.data, i8p), builder.extract_value(vp_.shape, 0),
             builder.extract_value(vp_.shape, 1), ptr(4), ptr(5), ptr(6), ptr(7), nmax_,
             flags_],
        )  # fmt: skip
        return context.get_dummy_value()

    return sig, codegen


_step_c_cache: dict[bool, object] = {}
# The callback calls vehicle.block.step_prepared (inlined into it at numba's IR level), or
# step_prepared_lite for a batch whose rows use no load-dependent tyre, Bosch cycle or
# PAC2002 (vehicle.block.needs_full_step): the same lanes bit for bit, and a cold run of
# such a batch (Case 2) compiles none of those features.  A plain kernel between the
# callback and the step (kernels.step_engine until issue 20's compile round) made LLVM
# optimise the whole linked chain once more: bench_compile.py, run:consensus 18.8-19.2
# against 20.8-21.9 CPU-s, run:all-laws 22.0 against 29.3, alternately on the same machine.


def _step_address(full: bool = True) -> int:
    """Address of the package's block step as a C callback (compiled or loaded once):
    over ``step_prepared``, or with ``full`` False over ``step_prepared_lite``."""
    c = _step_c_cache.get(full)
    if c is None:
        c = _step_c_cache[full] = block_step_cfunc(step_prepared if full else step_prepared_lite)
    return c.address


# The control law behind a C function pointer, as the block step: the engine's kernel is
# the same for every law (one cached kernel; a user's law compiles only its callback).
_LAW_C_SIG = types.float64(
    types.intp, types.voidptr, types.intp, types.intp, types.voidptr, types.float64,
    types.voidptr, types.intp,
)  # fmt: skip

_LAW_C_SRC = """
def _law_c(i, obs, n, n_obs, w, theta_i, row, n_row):
    return law(i, carray(obs, (n, n_obs), float64), carray(w, (n, n), float64), theta_i,
               carray(row, (n_row,), float64))
"""


def law_cfunc(law, cache=False):
    """The control law ``law`` (a numba kernel ``law(i, obs, W, theta_i, row) -> u``,
    :mod:`v2xsafety.control.laws.base`) as a C callback
    ``(i, obs*, N, N_OBS, W*, theta_i, row*, len(row)) -> u`` for the engine.

    With ``cache`` (the package's built-in laws) it is compiled as if written in the
    law's own source file, so numba keys its cache entry on that file; a user's law is
    compiled once per process.
    """
    ns = {"__name__": law.py_func.__module__, "law": law, "carray": _c_array,
          "float64": np.float64}  # fmt: skip
    where = inspect.getfile(law.py_func) if cache else "<v2xsafety law callback>"
    # named after the law: two laws of one file get two cache entries (see block_step_cfunc)
    name = f"_law_c_{law.py_func.__name__}"
    exec(compile(_LAW_C_SRC.replace("def _law_c(", f"def {name}("), where, "exec"), ns)
    return cfunc(_LAW_C_SIG, cache=cache)(ns[name])


@intrinsic
def _call_law(typingctx, addr, i, obs, w, theta_i, row):
    """The law at address ``addr`` (:func:`law_cfunc`): ``law(i, obs, W, theta_i, row)``."""
    if not (isinstance(addr, types.Integer) and isinstance(i, types.Integer)):
        return None
    sig = types.float64(addr, i, obs, w, theta_i, row)

    def codegen(context, builder, signature, args):
        a = signature.args
        i8p = ir.IntType(8).as_pointer()
        i64 = ir.IntType(64)
        obs_ = context.make_array(a[2])(context, builder, args[2])
        w_ = context.make_array(a[3])(context, builder, args[3])
        row_ = context.make_array(a[5])(context, builder, args[5])
        fnty = ir.FunctionType(
            ir.DoubleType(), [i64, i8p, i64, i64, i8p, ir.DoubleType(), i8p, i64]
        )
        fn = builder.inttoptr(args[0], fnty.as_pointer())
        return builder.call(
            fn,
            [context.cast(builder, args[1], a[1], types.intp),
             builder.bitcast(obs_.data, i8p), builder.extract_value(obs_.shape, 0),
             builder.extract_value(obs_.shape, 1), builder.bitcast(w_.data, i8p),
             context.cast(builder, args[4], a[4], types.float64),
             builder.bitcast(row_.data, i8p), builder.extract_value(row_.shape, 0)],
        )  # fmt: skip

    return sig, codegen


_law_c_cache: dict[int, tuple[object, object]] = {}


def _law_callback(law):
    """``law``'s C callback (:func:`law_cfunc`), compiled (or, for the package's laws,
    loaded from numba's cache) once per process; the law is kept alive beside it."""
    c = _law_c_cache.get(id(law))
    if c is None:
        c = (law, law_cfunc(law, cache=any(law is b for b in BUILTIN_LAWS)))
        _law_c_cache[id(law)] = c
    return c[1]


def _law_address(law) -> int:
    """Address of ``law``'s C callback (:func:`_law_callback`)."""
    return _law_callback(law).address


def call_law(law, i: int, obs: np.ndarray, W: np.ndarray, theta_i: float, row: np.ndarray) -> float:
    """``law(i, obs, W, theta_i, row)`` [m/s^2] called from Python through the law's C
    callback (:func:`_law_callback`: the one the engine runs), not through its dispatcher.

    The dispatcher would compile the law a second time, on its own: for ``aeb`` about
    0.6 CPU-s of a cold first run.  ``obs`` (N, N_OBS) and ``W`` (N, N) are C-contiguous
    float64 arrays; ``obs`` is written as the engine's kernel would (the law's memory).
    """
    fn = _law_callback(law).ctypes
    if not (obs.flags.c_contiguous and obs.dtype == np.float64 and obs.ndim == 2):
        raise ValueError("obs must be a C-contiguous float64 array (N, N_OBS)")
    w = np.ascontiguousarray(W, dtype=np.float64)
    r = np.ascontiguousarray(row, dtype=np.float64)
    return float(fn(int(i), obs.ctypes.data, obs.shape[0], obs.shape[1], w.ctypes.data,
                    float(theta_i), r.ctypes.data, r.shape[0]))  # fmt: skip


@intrinsic
def _view(typingctx, arr):
    """The whole C array ``arr`` as a view without a reference count (as
    :func:`_row`: no meminfo, no parent): the arrays the kernel hands to
    :func:`.loop.control` and :func:`.loop.advance` once per block and controller step would each
    cost an atomic increment and decrement per call (a callee takes a reference to every
    array argument; measured: a fifth of the engine's own time, ``bench_engine_cpu.py
    --trivial-step``); only for immediate use while ``arr`` is alive.  An intrinsic, not
    ``carray`` inlined at numba's IR level: one struct copy, nothing to type or inline
    per call site (compile time)."""
    if not (isinstance(arr, types.Array) and arr.layout == "C"):
        return None
    sig = arr(arr)

    def codegen(context, builder, signature, args):
        ary = context.make_array(signature.args[0])(context, builder, args[0])
        ary.meminfo = cgutils.get_null_value(ary.meminfo.type)
        ary.parent = cgutils.get_null_value(ary.parent.type)
        return ary._getvalue()

    return sig, codegen


# The impacts behind a C function pointer, as the block step: lanes.contacts (about 1
# CPU-s of compiling, and numba links a callee into each caller and optimises and
# generates it there again: advance, kernel) is needed only by a batch whose bumpers
# meet, so the kernel gets its address, 0 until a run of the process needed it: the
# kernel then stops at the block that did (loop.advance returns -1), and
# batch._run_blocks compiles or loads the callback and runs that block again from its
# start (a block is set up from the batch's inputs alone: the same bits).  contacts is
# inlined at numba's IR level into the callback (no dispatcher of its own, compiled and
# cached once beside it), and the callbacks build their arrays with _c_array, not carray:
# a cold run of Case 2 under aeb (whose SV2I run collides) about 0.7 CPU-s less in paired
# in-process runs; bench_compile.py rounds alternated with 3132fde read -1.0 to +0.9 for
# run:aeb, within the machine's swing.
_CONTACTS_C_SIG = types.void(
    types.voidptr, types.voidptr, types.intp, types.voidptr, types.voidptr, types.intp,
    types.float64, types.float64, types.float64, types.voidptr, types.voidptr, types.voidptr,
)  # fmt: skip

_CONTACTS_C_SRC = """
def _contacts_c(st, live, n, gap_len, mass, contact, e, count_speed, tt, acc, n_imp, dv_imp):
    contacts(carray(st, (n, NSL), float64), carray(live, (BS,), bool_), n,
             carray(gap_len, (n,), float64), carray(mass, (n,), float64), contact != 0, e,
             count_speed, tt, carray(acc, (NACC, n, BS), float64),
             carray(n_imp, (BS, n), float64), carray(dv_imp, (BS, n), float64))
"""


def contacts_cfunc(cache=True):
    """:func:`.lanes.contacts` as a C callback ``(st*, live*, N, gap_len*, mass*,
    contact, e, count_speed, tt, acc*, n_imp*, dv_imp*)`` for the engine (``st`` (N,
    NS * BS), ``live`` (BS,), ``acc`` (NACC, N, BS), ``n_imp`` and ``dv_imp`` (BS, N)),
    compiled as if written in ``contacts``'s own source file (its cache entry is keyed
    on that file)."""
    ns = {"__name__": contacts.py_func.__module__, "contacts": contacts, "carray": _c_array,
          "float64": np.float64, "bool_": np.bool_, "NSL": vk.NS * BS, "BS": BS,
          "NACC": NACC}  # fmt: skip
    exec(compile(_CONTACTS_C_SRC, inspect.getfile(contacts.py_func), "exec"), ns)
    return cfunc(_CONTACTS_C_SIG, cache=cache)(ns["_contacts_c"])


_contacts_c_cache: list = []


def _contacts_address(compile_: bool = True) -> int:
    """Address of the impacts' C callback, compiled or loaded on the first call with
    ``compile_`` (once per process); 0 while it is not (with ``compile_`` False)."""
    if not _contacts_c_cache:
        if not compile_:
            return 0
        _contacts_c_cache.append(contacts_cfunc())
    return _contacts_c_cache[0].address


@intrinsic
def _call_contacts(typingctx, addr, st, live, gap_len, mass, contact, e, count_speed, tt,
                   acc, n_imp, dv_imp):  # fmt: skip
    """The impacts at address ``addr`` (:func:`contacts_cfunc`) on these block arrays:
    ``contacts(st, live, N, gap_len, mass, contact, e, count_speed, tt, acc, n_imp,
    dv_imp)``, N the rows of ``st``."""
    if not isinstance(addr, types.Integer):
        return None
    sig = types.void(addr, st, live, gap_len, mass, contact, e, count_speed, tt, acc,
                     n_imp, dv_imp)  # fmt: skip

    def codegen(context, builder, signature, args):
        a = signature.args
        i8p = ir.IntType(8).as_pointer()
        i64 = ir.IntType(64)
        dbl = ir.DoubleType()

        def ptr(k):
            ary = context.make_array(a[k])(context, builder, args[k])
            return builder.bitcast(ary.data, i8p)

        st_ = context.make_array(a[1])(context, builder, args[1])
        fnty = ir.FunctionType(
            ir.VoidType(), [i8p, i8p, i64, i8p, i8p, i64, dbl, dbl, dbl, i8p, i8p, i8p]
        )
        fn = builder.inttoptr(args[0], fnty.as_pointer())
        f64 = [context.cast(builder, args[k], a[k], types.float64) for k in (6, 7, 8)]
        builder.call(
            fn,
            [ptr(1), ptr(2), builder.extract_value(st_.shape, 0), ptr(3), ptr(4),
             context.cast(builder, args[5], a[5], types.intp), *f64, ptr(9), ptr(10),
             ptr(11)],
        )  # fmt: skip
        return context.get_dummy_value()

    return sig, codegen
