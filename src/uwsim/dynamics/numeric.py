"""Numerical evaluation of a CasADi Function in place on numpy arrays.

A plain CasADi call from Python converts every argument and result (tens of
microseconds); a :class:`BufferedFunction` binds numpy arrays to the Function's inputs
and outputs once (``Function.buffer``) and then evaluates with no conversion at all,
about a microsecond for the water forces. The Python water callback and the
Gauss-Markov current evaluate the one definition of their equations this way.
"""

from __future__ import annotations

import casadi as ca
import numpy as np


def _dense_float_buffer(array: np.ndarray, size: int, what: str) -> np.ndarray:
    if not (isinstance(array, np.ndarray) and array.dtype == np.float64 and array.flags.c_contiguous
            and array.size == size):
        raise ValueError(f"{what} must be a contiguous float64 array of {size} entries")
    return array


class BufferedFunction:
    """``fn`` evaluated on bound numpy arrays.

    Args:
        fn: a CasADi Function with dense inputs and outputs.
        bind: optional arrays to read input i from (e.g. views into an MjData, which must
            stay contiguous and alive); the others get arrays of their own in :attr:`inputs`.

    :attr:`inputs` and :attr:`outputs` are the bound arrays (flat, column-major for
    matrices, as CasADi stores them); :meth:`evaluate` fills the outputs from the inputs.
    """

    def __init__(self, fn: ca.Function, bind: dict[int, np.ndarray] | None = None):
        bind = bind or {}
        for i in range(fn.n_in()):
            if not fn.sparsity_in(i).is_dense():
                raise ValueError(f"input {fn.name_in(i)} of {fn.name()} is not dense")
        for i in range(fn.n_out()):
            if not fn.sparsity_out(i).is_dense():
                raise ValueError(f"output {fn.name_out(i)} of {fn.name()} is not dense")
        self.fn = fn
        self.inputs = [
            _dense_float_buffer(bind[i], fn.numel_in(i), f"input {fn.name_in(i)}") if i in bind
            else np.zeros(fn.numel_in(i)) for i in range(fn.n_in())
        ]
        self.outputs = [np.zeros(fn.numel_out(i)) for i in range(fn.n_out())]
        self._buffer, self.evaluate = fn.buffer()
        """evaluate(): fill :attr:`outputs` from :attr:`inputs` (no arguments, no copies)."""
        for i, a in enumerate(self.inputs):
            self._buffer.set_arg(i, memoryview(a))
        for i, a in enumerate(self.outputs):
            self._buffer.set_res(i, memoryview(a))

    def __call__(self, *args) -> tuple[np.ndarray, ...]:
        """Copy ``args`` into the unbound inputs (in order), evaluate, return copies of the outputs."""
        for a, value in zip(self.inputs, args):
            a[:] = np.ravel(np.asarray(value, dtype=float), order="F")
        self.evaluate()
        return tuple(o.copy() for o in self.outputs)
