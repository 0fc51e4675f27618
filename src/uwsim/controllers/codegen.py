"""CasADi Functions compiled to C on first use, cached, and called through ctypes.

:func:`compile_function` turns a CasADi Function with dense inputs and outputs into a
:class:`CompiledFunction`: its C code (CasADi's code generator) is compiled with the
system C compiler (``cc -O2 -shared -fPIC``) into the per-user cache that the native
water callback uses (:mod:`uwsim.plant.native`), keyed by a hash of the function's
serialization (exact, and about a third of the time of generating its C: a cached library
never needs the C), the code generator's options and version, CasADi's version, the platform
and the compiler, built beside its target and renamed into place (concurrent builders never
see half a file). The compiler runs once per machine and change of the function; later
processes load the cached library.

The call goes through ctypes with the argument and result pointers set up once: the
caller writes the inputs into :attr:`CompiledFunction.inputs` (numpy arrays in CasADi's
column-major layout), calls, and reads :attr:`CompiledFunction.outputs`; a call costs a
few microseconds beside the function's own arithmetic. Without a C compiler (or when
the build fails, or ``UWSIM_NO_CODEGEN`` is set) the same object evaluates the CasADi
Function itself (:attr:`CompiledFunction.path` ``"casadi"``, with the reason in
:attr:`CompiledFunction.reason`): same inputs, same outputs, same numbers to rounding.
"""

from __future__ import annotations

import ctypes
import os
import subprocess
import tempfile
from pathlib import Path

import casadi as ca
import numpy as np

from ..ccompile import cache_dir, find_compiler, library_key

FLAGS = ("-O2", "-shared", "-fPIC")


class CodegenUnavailable(RuntimeError):
    """The function cannot be compiled here; the message says why."""


def _compiler() -> str:
    cc = find_compiler()
    if cc is None:
        raise CodegenUnavailable("no C compiler found (tried $CC, cc, gcc, clang)")
    return cc


CODEGEN_OPTIONS = {"with_header": False, "casadi_int": "long long int"}
"""CasADi's code generator options (part of a library's cache key: they change the C)."""

GENERATOR_VERSION = 1
"""Part of a library's cache key: raise it with any change to :func:`generated_c` or to what
:class:`CompiledFunction` expects of a library beyond CODEGEN_OPTIONS (the key does not see the C)."""


def generated_c(fn: ca.Function) -> str:
    """The C code of ``fn`` (CasADi's code generator, no header, double precision); a change
    here must raise GENERATOR_VERSION."""
    cg = ca.CodeGenerator(f"{fn.name()}.c", CODEGEN_OPTIONS)
    cg.add(fn)
    return cg.dump()


def function_key(fn: ca.Function, cc: str) -> str:
    """The cache key of ``fn``'s library (:func:`uwsim.ccompile.library_key`): its serialization
    (CasADi's exact text of the function, the same in every process), the generator's options and
    version and CasADi's version stand for its C."""
    return library_key([fn.serialize().encode(), repr(sorted(CODEGEN_OPTIONS.items())).encode(),
                        str(GENERATOR_VERSION).encode(), ca.__version__.encode()], cc, FLAGS)


def build(fn: ca.Function, stem: str) -> Path:
    """Compile ``fn``'s C (:func:`generated_c`) into the cache as ``<stem>-<key>.so``
    (:func:`function_key`); a library already there is returned without generating the C."""
    cc = _compiler()
    try:
        key = function_key(fn, cc)
    except RuntimeError as exc:  # e.g. a function CasADi cannot serialize
        raise CodegenUnavailable(f"cannot key {fn.name()} for the cache: {exc}") from exc
    target = cache_dir() / f"{stem}-{key}.so"
    if target.exists():
        return target
    try:
        text = generated_c(fn)
    except RuntimeError as exc:  # CasADi cannot generate this function's C
        raise CodegenUnavailable(f"cannot generate the C of {fn.name()}: {exc}") from exc
    tmp_c = tmp_so = None
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp_c = tempfile.mkstemp(suffix=".c", dir=target.parent)
        with os.fdopen(fd, "w") as f:
            f.write(text)
        fd, tmp_so = tempfile.mkstemp(suffix=".so", dir=target.parent)
        os.close(fd)
        result = subprocess.run([cc, *FLAGS, "-o", tmp_so, tmp_c, "-lm"], capture_output=True, text=True,
                                timeout=300)
        if result.returncode != 0:
            raise CodegenUnavailable(f"{cc} exited with status {result.returncode}: {result.stderr.strip()[:500]}")
        os.replace(tmp_so, target)
        os.replace(tmp_c, target.with_suffix(".c"))  # the exact C compiled, kept beside the library
    except (OSError, subprocess.SubprocessError) as exc:
        raise CodegenUnavailable(f"cannot build {stem} into {target.parent}: {exc}") from exc
    finally:
        for tmp in (tmp_c, tmp_so):
            if tmp is not None and os.path.exists(tmp):
                os.unlink(tmp)
    return target


def _dense_array(sparsity: ca.Sparsity) -> np.ndarray:
    """A zero array of a dense CasADi shape, column-major (vectors as 1-D)."""
    rows, cols = sparsity.size1(), sparsity.size2()
    return np.zeros(rows) if cols == 1 else np.zeros((rows, cols), order="F")


class CompiledFunction:
    """A CasADi Function with dense inputs and outputs, called on preallocated arrays.

    Write the inputs into ``inputs[i]`` (in place), call, read ``outputs[j]``. ``path`` is
    "compiled" (generated C through ctypes) or "casadi" (CasADi's own evaluation: no
    compiler, or the build failed; ``reason`` says why).
    """

    def __init__(self, fn: ca.Function, library: Path | None = None, reason: str = ""):
        for i in range(fn.n_in()):
            if not fn.sparsity_in(i).is_dense():
                raise ValueError(f"{fn.name()}: input {fn.name_in(i)} is not dense")
        self.fn = fn
        self.inputs = [_dense_array(fn.sparsity_in(i)) for i in range(fn.n_in())]
        self.outputs = [_dense_array(fn.sparsity_out(i)) for i in range(fn.n_out())]
        self.reason = reason
        self.path = "casadi" if library is None else "compiled"
        if library is not None:
            self._bind(library)

    def _bind(self, library: Path):
        fn, name = self.fn, self.fn.name()
        self._lib = lib = ctypes.CDLL(str(library))
        self._eval = getattr(lib, name)
        self._eval.restype = ctypes.c_int
        self._eval.argtypes = [ctypes.c_void_p] * 4 + [ctypes.c_int]
        getattr(lib, f"{name}_incref")()
        checkout = getattr(lib, f"{name}_checkout")
        checkout.restype = ctypes.c_int
        self._mem = checkout()
        double_p = ctypes.POINTER(ctypes.c_double)
        self._arg = (double_p * max(fn.sz_arg(), 1))(*[a.ctypes.data_as(double_p) for a in self.inputs])
        self._res = (double_p * max(fn.sz_res(), 1))(*[r.ctypes.data_as(double_p) for r in self.outputs])
        self._iw = np.zeros(max(fn.sz_iw(), 1), dtype=np.int64)
        self._w = np.zeros(max(fn.sz_w(), 1))
        self._call_args = (ctypes.cast(self._arg, ctypes.c_void_p), ctypes.cast(self._res, ctypes.c_void_p),
                           self._iw.ctypes.data, self._w.ctypes.data, self._mem)

    def share_input(self, i: int, array: np.ndarray) -> None:
        """Read input i from ``array`` itself from now on (not a copy: e.g. another function's
        output, so that nothing is copied between the calls); float64, column-major, the input's shape."""
        want = self.inputs[i].shape
        if array.shape != want or array.dtype != np.float64 or not array.flags.f_contiguous:
            raise ValueError(f"{self.fn.name()}: input {self.fn.name_in(i)} takes a column-major float64 array "
                             f"of shape {want}, not {array.dtype} {array.shape}")
        self.inputs[i] = array
        if self.path == "compiled":
            self._arg[i] = array.ctypes.data_as(ctypes.POINTER(ctypes.c_double))

    def __call__(self) -> list[np.ndarray]:
        """Evaluate on :attr:`inputs` into :attr:`outputs` (and return them)."""
        if self.path == "compiled":
            if self._eval(*self._call_args) != 0:
                raise ArithmeticError(f"{self.fn.name()} failed")
            return self.outputs
        values = self.fn.call([ca.DM(a) for a in self.inputs])
        for out, value in zip(self.outputs, values):
            out[...] = value.full().reshape(out.shape, order="F")
        return self.outputs


def densified(fn: ca.Function) -> ca.Function:
    """``fn`` with every output dense (structural zeros written out), same name and inputs."""
    args = fn.mx_in()
    return ca.Function(fn.name(), args, [ca.densify(r) for r in fn.call(args)], fn.name_in(), fn.name_out())


def built(fn: ca.Function) -> tuple[ca.Function, Path | None, str]:
    """(``fn`` densified, its compiled library or None, why none): the build behind
    :func:`compile_function`, for callers that make several CompiledFunctions of one."""
    fn = densified(fn)
    if os.environ.get("UWSIM_NO_CODEGEN"):
        return fn, None, "UWSIM_NO_CODEGEN is set"
    try:
        return fn, build(fn, f"codegen-{fn.name()}"), ""
    except (CodegenUnavailable, OSError) as exc:
        return fn, None, str(exc)


def from_build(fn: ca.Function, library: Path | None, reason: str) -> CompiledFunction:
    """A CompiledFunction of :func:`built`'s result (CasADi's evaluation where the library
    is missing or does not load)."""
    if library is not None:
        try:
            return CompiledFunction(fn, library)
        except (OSError, AttributeError) as exc:
            reason = f"cannot load {library}: {exc}"
    return CompiledFunction(fn, reason=reason)


def compile_function(fn: ca.Function) -> CompiledFunction:
    """``fn`` (its outputs densified) compiled (cached, see the module docstring), or evaluated
    by CasADi where it cannot be."""
    return from_build(*built(fn))


__all__ = ["CodegenUnavailable", "CompiledFunction", "built", "compile_function", "from_build", "generated_c"]
