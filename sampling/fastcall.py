"""Calling a planner's compiled chunk without numba's per-call type dispatch.

A numba ``Dispatcher`` call first computes the type of every argument and
looks the signature up among its overloads, then unboxes the arguments and
runs the machine code.  A bidirectional chunk took 18 arguments holding 71
arrays (two trees of 14, the checker's 29, the buffers; now pre-unboxed, see
below), and the typing
alone costs more than the unboxing: measured on ``paper000-env1``, a
zero-iteration ``bidir_chunk`` call takes 10-17 us through the dispatcher and
about 3 us through the overload's ``entry_point`` (the CPython wrapper numba
compiled for that signature, which unboxes and runs), and 46-73 us against
29 us right after an OMPL run has evicted the caches (issue 9: most easy
queries end in that one call).

:class:`BoundChunk` resolves the overload once per argument *layout* -- the
arrays the caller builds with fixed dtypes and dimensions for the lifetime
of one :class:`sampling.api.Problem` -- and calls its entry point from then
on.  The entry point does not check types: given an int64 array where the
signature has float64, a strided view where it has a C-contiguous one, or a
float where it has an int, it silently computes with the wrong bits.  So
every call compares the Python types of the arguments with those it was
resolved for (``tuple(map(type, args))``, about a microsecond) and goes
through the dispatcher on any difference (a float for an int, a list for an
array, a tuple of another length is caught there); the dtype, dimension and
contiguity of the arrays are the caller's promise, kept by construction in
:mod:`sampling.bidirectional` (``Tree`` allocates its arrays with fixed
dtypes, C-contiguous, also when it grows: ``tests/test_front_fixed_cost.py``).
Resolution happens after an ordinary dispatcher call (which compiles or
loads the overload when needed), so results are bit for bit the dispatcher's.

Pre-unboxed arguments (:class:`NativeArgs`)
-------------------------------------------
Even through the entry point, every call unboxes each array again (its
object, size, data pointer, shape and strides: about 0.1 us an array, several
times that with the caches cold, and the chunk has 71 of them).  The
arguments of one run never change between calls, so :class:`NativeArgs`
writes their *native* representation -- what numba's unboxing of the tuple
produces -- once into a byte array, and the compiled function reads the
tuple back from it (:func:`load_native`, one load) given the tuple's numba
type as a ``TypeRef`` argument (which unboxes to nothing).  A call then
unboxes one array.  The representation of an array of ``ndim`` dimensions
is numba's array data model, ``(meminfo, parent, nitems, itemsize, data,
shape[ndim], strides[ndim])``, all 8-byte words, a tuple's the concatenation
of its members' (so only tuples of arrays are accepted, and the compiled
side checks the byte count, :func:`native_size`).  ``meminfo`` is null, as
numba's unboxing leaves it in code compiled without NRT (``_nrt=False``):
the compiled function never owns or frees the arrays.  The byte array holds
raw pointers: the arrays must stay alive and in place while it is used
(:class:`NativeArgs` keeps a reference to the tuple).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numba import typeof, types
from numba.extending import intrinsic
from numba.np.arrayobj import make_array

__all__ = ["BoundChunk", "NativeArgs", "load_native", "native_size"]


class BoundChunk:
    """A compiled function called through the entry point of one overload.

    Parameters
    ----------
    dispatcher : numba Dispatcher
        The ``@njit`` function.

    Notes
    -----
    The first call goes through ``dispatcher`` and then looks up the overload
    of the arguments' types (``dispatcher.typeof_pyval`` per argument, tens of
    microseconds, once); every later call uses its ``entry_point``.  Keep one
    instance per argument layout (e.g. in ``Problem.workspace``).  When the
    overload cannot be found (another numba version, object mode), every
    call goes through the dispatcher.
    """

    __slots__ = ("_call", "_types", "dispatcher")

    def __init__(self, dispatcher: Any) -> None:
        self.dispatcher = dispatcher
        self._call: Any = None
        self._types: tuple[type, ...] = ()

    def __call__(self, *args: Any) -> Any:
        call = self._call
        if call is not None:
            if tuple(map(type, args)) == self._types:
                return call(*args)
            return self.dispatcher(*args)  # another layout: numba's own typing
        out = self.dispatcher(*args)
        self._call = self._resolve(args)
        self._types = tuple(map(type, args))
        return out

    @property
    def entry(self) -> Any:
        """The resolved callable (the overload's entry point), ``None`` before the first call.

        For a caller that builds its argument tuple itself, once, and so can
        skip the per-call type comparison (:class:`sampling.bidirectional.BidirRun`).
        """
        return self._call

    def _resolve(self, args: tuple[Any, ...]) -> Any:
        d = self.dispatcher
        try:
            sig = tuple(d.typeof_pyval(a) for a in args)
            entry = d.overloads[sig].entry_point
        except (AttributeError, KeyError, TypeError):
            return d
        return entry if callable(entry) else d


@intrinsic
def load_native(typingctx: Any, blob: Any, tref: Any) -> Any:
    """The value of type ``tref`` whose native representation ``blob`` (uint8, C) holds.

    Compiled code only; ``blob`` must hold :func:`native_size` ``(tref)`` bytes
    written by :class:`NativeArgs` for a value of exactly that type.
    """
    ty = tref.instance_type

    def codegen(context: Any, builder: Any, sig: Any, args: Any) -> Any:
        arr = make_array(sig.args[0])(context, builder, args[0])
        dm = context.data_model_manager[ty]
        ptr = builder.bitcast(arr.data, dm.get_data_type().as_pointer())
        return dm.from_data(builder, builder.load(ptr))

    return ty(blob, tref), codegen


@intrinsic
def native_size(typingctx: Any, tref: Any) -> Any:
    """Bytes of the native representation of a value of type ``tref`` (a compile-time constant)."""
    ty = tref.instance_type

    def codegen(context: Any, builder: Any, sig: Any, args: Any) -> Any:
        dm = context.data_model_manager[ty]
        return context.get_constant(types.intp, context.get_abi_sizeof(dm.get_data_type()))

    return types.intp(tref), codegen


def _words(value: Any, out: list[int], key: list[Any]) -> None:
    if isinstance(value, tuple):
        key.append((type(value), len(value)))
        for v in value:
            _words(v, out, key)
        return
    if type(value) is not np.ndarray:
        raise TypeError(f"NativeArgs: only tuples of numpy arrays, got {type(value).__name__}")
    out += (0, id(value), value.size, value.itemsize, value.ctypes.data)
    out += value.shape
    out += value.strides
    f = value.flags
    key.append((value.dtype, value.ndim, f.c_contiguous, f.f_contiguous, f.writeable, f.aligned))


#: ``numba.typeof`` of an argument tuple, by the Python types, dtypes, dimensions and flags of
#: its members: all that numba's type of a tuple of arrays depends on (``typeof`` of a tuple
#: of 71 arrays takes milliseconds; a run's trees are rebound each time they grow).
_TYPES: dict[tuple[Any, ...], Any] = {}


class NativeArgs:
    """A tuple of arrays in its native (unboxed) form, for :func:`load_native` (see above).

    Parameters
    ----------
    args : tuple
        Arrays and tuples (named or not) of arrays, nested.  Kept alive here.

    Attributes
    ----------
    blob : numpy.ndarray, uint8
        The native words.
    tref : numba type
        ``numba.typeof(args)``: pass it with ``blob`` (it becomes a ``TypeRef``).
    """

    __slots__ = ("args", "blob", "tref")

    def __reduce__(self) -> Any:
        raise TypeError("NativeArgs holds raw pointers into its arrays: it cannot be copied")

    def __deepcopy__(self, memo: dict[int, Any]) -> Any:
        raise TypeError("NativeArgs holds raw pointers into its arrays: it cannot be copied")

    def __init__(self, args: tuple[Any, ...]) -> None:
        words: list[int] = []
        key: list[Any] = []
        _words(args, words, key)
        self.args = args
        self.blob = np.array(words, dtype=np.int64).view(np.uint8)
        k = tuple(key)
        tref = _TYPES.get(k)
        if tref is None:
            tref = _TYPES[k] = typeof(args)
        self.tref = tref
