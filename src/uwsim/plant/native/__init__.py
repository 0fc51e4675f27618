"""Compiled hydrodynamics callback: generated C and ``hydro.c`` built on first use, loaded with ctypes.

The physics of the compiled callback is generated, not written: the CasADi
Functions of :mod:`uwsim.plant.water_kernel` (built from the force terms of
:mod:`uwsim.dynamics.terms`) and :mod:`uwsim.plant.actuator_kernel` (from
:mod:`uwsim.dynamics.actuator_models`) go through CasADi's code generator
(:func:`generated_c`), and ``actuators.c`` and ``hydro.c`` (the glue: loops, dispatch,
divergence check, finding a Gauss-Markov segment's samples) are appended to that
code; the Python paths evaluate the same Functions. It serves two currents:

* :class:`uwsim.dynamics.currents.ConstantCurrent` (a fixed v_c_n, a_c = 0);
* :class:`uwsim.dynamics.currents.GaussMarkovCurrent` itself (not a subclass): v_c_n(t)
  and its rate a_c_n(t) are computed in C at each stage's time ``d->time``
  from the samples that Python hands over before every ``mj_step``
  (:meth:`NativeHydro.hand_over`), with the relative velocity, M_A nu_c' and
  the Froude-Krylov force rho V a_c at the centre of buoyancy.

Every other current (:class:`uwsim.dynamics.currents.FieldCurrent`, user models) needs
arbitrary Python functions of time and position and runs the Python callback.

The same library runs the physics steps themselves in a C loop (:meth:`NativeHydro.run`,
``uwsim_hydro_run`` calling ``mj_step``), optionally advancing a vehicle's thrusters and
fins before each step (``actuators.c``, a loop calling the generated step of each
actuator, :mod:`uwsim.plant.actuator_kernel`, driven by :class:`NativeActuators`); Python is back between calls only to hand Gauss-Markov
samples over. A MuJoCo error (``mju_error``) inside those ``mj_step`` calls is outside the
Python bindings' error interception (they catch errors around their own calls only), so it
would not become ``mujoco.FatalError`` as in a Python loop but take MuJoCo's default
handling; none could be provoked in a vehicle scene (a 1 KiB arena still steps), so that
path is untested.

It is compiled with the system C compiler (``cc`` with :data:`FLAGS`) into a
per-user cache keyed by a hash of the source (generated and glue) and the
platform, so the compiler runs once per machine and once per change of the
equations; the exact C compiled is kept beside the library (``hydro-<key>.c``).

The C code includes no MuJoCo header: it reads and writes the MjData arrays
through raw pointers (numpy's ``.ctypes.data``, stable for the life of an
MjData) and calls ``mj_factorM`` and ``mj_getState`` through function pointers
taken from the very libmujoco that the ``mujoco`` package loaded.

MuJoCo's Python bindings accept a ctypes function pointer (a ``ctypes._CFuncPtr``
such as ``lib.uwsim_hydro_passive``) in ``mujoco.set_mjcb_passive`` and then call
the C function directly; ``get_mjcb_passive`` returns that same object. The C
callback serves one :class:`NativeHydro` context at a time (the one made active
while its Simulator steps) and does nothing for any other mjModel/mjData, so
model compilation and other simulators are unaffected.

:func:`load` returns the library, or raises :class:`NativeUnavailable` with the
reason (no compiler, failed build, libmujoco not found); :func:`unavailable_reason`
says the same without raising.
"""

from __future__ import annotations

import contextlib
import ctypes
import functools
import glob
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import math

import mujoco
import numpy as np

from ...ccompile import cache_dir, find_compiler, library_key
from ...dynamics import terms
import casadi as ca

from ...dynamics.currents import GaussMarkovCurrent, segment_of
from .. import actuator_kernel, water_kernel
from ..mjutil import CALLBACK_LOCK, water_callback

GLUE = Path(__file__).with_name("hydro.c")
"""The hand-written part of the C source (no physics), shipped inside the package."""
ACTUATORS = Path(__file__).with_name("actuators.c")
"""The loop over a set's thrusters and fins (no physics: it calls the generated step of each)."""


FLAGS = ("-O2", "-shared", "-fPIC", "-fno-semantic-interposition")
"""Compiler flags. Without -fno-semantic-interposition, -fPIC makes every call from the glue to
a generated (exported) function go through the PLT, never inlined or specialised."""


class NativeUnavailable(RuntimeError):
    """The compiled callback cannot be built or loaded here; the message says why."""


_double_p = ctypes.POINTER(ctypes.c_double)
_FACTOR_M = ctypes.CFUNCTYPE(None, ctypes.c_void_p, ctypes.c_void_p)
_GET_STATE = ctypes.CFUNCTYPE(None, ctypes.c_void_p, ctypes.c_void_p, _double_p, ctypes.c_int)


class _Context(ctypes.Structure):
    """Mirror of ``uwsim_hydro_ctx`` in hydro.c (same fields, same order)."""

    _fields_ = [
        ("model", ctypes.c_void_p),
        ("data", ctypes.c_void_p),
        ("qvel", ctypes.c_void_p),
        ("xmat", ctypes.c_void_p),
        ("qfrc_passive", ctypes.c_void_p),
        ("M", ctypes.c_void_p),
        ("M_index", ctypes.c_int * 21),
        ("factorM", _FACTOR_M),
        ("getState", _GET_STATE),
        ("state_time", ctypes.c_int),
        ("max_speed", ctypes.c_double),
        ("theta", ctypes.c_void_p),
        ("v_c_n", ctypes.c_double * 3),
        ("tau_cmd", ctypes.c_double * 6),
        ("gm_on", ctypes.c_int),
        ("gm_period", ctypes.c_double),
        ("gm_k0", ctypes.c_double),
        ("gm_n", ctypes.c_int),
        ("gm_x", ctypes.c_void_p),
        ("failed", ctypes.c_int),
        ("fail_time", ctypes.c_double),
        ("fail_qvel", ctypes.c_double * 6),
        ("step", _FACTOR_M),
    ]


class _Actuators(ctypes.Structure):
    """Mirror of ``uwsim_actuators`` in actuators.c (same fields, same order): pointers to arrays."""

    _fields_ = [("n_thrusters", ctypes.c_int), ("n_fins", ctypes.c_int)] + [
        (name, ctypes.c_void_p) for name in ("command", "t_theta", "f_theta", "x", "delta", "alpha", "wrench")]


def _compiler() -> str:
    cc = find_compiler()
    if cc is None:
        raise NativeUnavailable("no C compiler found (tried $CC, cc, gcc, clang)")
    return cc


def generated_c() -> str:
    """C source of the Functions of :func:`uwsim.plant.water_kernel.functions` and
    :func:`uwsim.plant.actuator_kernel.functions`, and the work sizes ``UWSIM_SZ_ARG``,
    ``_RES``, ``_IW``, ``_W`` that a caller's arrays need, and the lengths of an actuator's
    coefficients ``UWSIM_THRUSTER_NP``, ``UWSIM_FIN_NP``."""
    functions = water_kernel.functions() + actuator_kernel.functions()
    cg = ca.CodeGenerator("uwsim_kernel.c", {"with_header": False, "casadi_real": "double"})
    for f in functions:
        cg.add(f)
    sizes = {k: max(getattr(f, f"sz_{k.lower()}")() for f in functions) for k in ("ARG", "RES", "IW", "W")}
    defines = "".join(f"#define UWSIM_SZ_{k} {max(v, 1)}\n" for k, v in sizes.items())
    defines += (f"#define UWSIM_THRUSTER_NP {len(actuator_kernel.THRUSTER_PARAMETERS)}\n"
                f"#define UWSIM_FIN_NP {len(actuator_kernel.FIN_PARAMETERS)}\n")
    return ("/* generated by uwsim.plant.native.generated_c() from uwsim.dynamics.terms and "
            f"uwsim.dynamics.actuator_models: do not edit */\n{defines}{cg.dump()}")


def source() -> str:
    """The C compiled: the generated kernels (:func:`generated_c`), the actuator loop ``actuators.c``,
    then the glue ``hydro.c``."""
    return "\n".join([generated_c(), f"/* ---- {ACTUATORS.name} ---- */", ACTUATORS.read_text(),
                      f"/* ---- {GLUE.name} ---- */", GLUE.read_text()])


def _build() -> Path:
    """Compile :func:`source` into the cache (once per source, platform and compiler)."""
    text = source()
    cc = _compiler()
    flags = list(FLAGS)
    target = cache_dir() / f"hydro-{library_key([text.encode()], cc, flags)}.so"
    if target.exists():
        return target
    c_file = target.with_suffix(".c")
    tmp = None
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp_c = tempfile.mkstemp(suffix=".c", dir=target.parent)
        with os.fdopen(fd, "w") as f:
            f.write(text)
        os.replace(tmp_c, c_file)
        # build beside the target and rename: concurrent builders never see half a file
        fd, tmp = tempfile.mkstemp(suffix=".so", dir=target.parent)
        os.close(fd)
        result = subprocess.run([cc, *flags, "-o", tmp, str(c_file), "-lm"],
                                capture_output=True, text=True, timeout=120)
        if result.returncode != 0:
            raise NativeUnavailable(f"{cc} exited with status {result.returncode} building "
                                    f"{c_file}: {result.stderr.strip()}")
        os.replace(tmp, target)
    except (OSError, subprocess.SubprocessError) as exc:
        raise NativeUnavailable(f"cannot build {c_file.name} into {target.parent}: {exc}") from exc
    finally:
        if tmp is not None and os.path.exists(tmp):
            os.unlink(tmp)
    return target


def _libmujoco() -> ctypes.CDLL:
    """The libmujoco the ``mujoco`` package already loaded (never a second copy)."""
    package = Path(mujoco.__file__).parent
    candidates = sorted(glob.glob(str(package / "libmujoco*.so*")) + glob.glob(str(package / "libmujoco*.dylib")))
    for path in candidates:
        try:
            return ctypes.CDLL(path, mode=os.RTLD_NOW | os.RTLD_NOLOAD)
        except OSError:
            continue
    raise NativeUnavailable(f"no loaded libmujoco found beside the mujoco package in {package} "
                            f"(candidates: {candidates})")


class _Library:
    """The compiled callback library and the MuJoCo functions it calls."""

    def __init__(self):
        if os.name != "posix":
            raise NativeUnavailable(f"not supported on {sys.platform}")
        mj = _libmujoco()
        try:
            self.factorM = ctypes.cast(mj.mj_factorM, _FACTOR_M)
            self.step = ctypes.cast(mj.mj_step, _FACTOR_M)
            self.getState = ctypes.cast(mj.mj_getState, _GET_STATE)
        except AttributeError as exc:
            raise NativeUnavailable(f"libmujoco {mujoco.__version__} lacks a function: {exc}") from exc
        path = _build()
        try:
            lib = ctypes.CDLL(str(path))
            self.activate = lib.uwsim_hydro_activate
            self.passive = lib.uwsim_hydro_passive
            self.run = lib.uwsim_hydro_run
            self.actuators_step = lib.uwsim_actuators_step
        except (OSError, AttributeError) as exc:
            raise NativeUnavailable(f"cannot load {path}: {exc}") from exc
        self.run.restype = ctypes.c_int
        self.run.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_int, ctypes.c_double]
        self.actuators_step.restype = None
        self.actuators_step.argtypes = [ctypes.c_void_p, ctypes.c_double, ctypes.c_void_p]
        self.activate.restype = ctypes.c_void_p
        self.activate.argtypes = [ctypes.c_void_p]
        self.passive.restype = None
        self.passive.argtypes = [ctypes.c_void_p, ctypes.c_void_p]


@functools.cache
def _load_once() -> _Library | NativeUnavailable:
    try:
        return _Library()
    except NativeUnavailable as exc:
        return exc


def load() -> _Library:
    """The compiled callback library, built and loaded once per process.

    Raises NativeUnavailable with the reason; a failure is remembered, not retried.
    """
    result = _load_once()
    if isinstance(result, NativeUnavailable):
        raise NativeUnavailable(str(result))
    return result


def unavailable_reason() -> str | None:
    """Why the compiled callback cannot be used here, or None when it can."""
    result = _load_once()
    return str(result) if isinstance(result, NativeUnavailable) else None


def _address(obj, what: str) -> int:
    address = getattr(obj, "_address", None)
    if not isinstance(address, int) or address == 0:
        raise NativeUnavailable(f"this mujoco ({mujoco.__version__}) does not expose {what}._address")
    return address


def _pointer(view: np.ndarray) -> int:
    if view.dtype != np.float64 or not view.flags.c_contiguous:
        raise NativeUnavailable(f"expected a contiguous float64 MjData view, found {view.dtype}")
    return view.ctypes.data


class NativeHydro:
    """The compiled water callback for one Simulator.

    Args:
        model, data: the Simulator's MjModel and MjData.
        params: its :class:`uwsim.dynamics.params.VehicleParams`.
        qvel, xmat, qfrc_passive: views of the free joint's qvel, the body's xmat and
            the free joint's qfrc_passive inside ``data``.
        M_index: the free joint's lower 6x6 triangle (row by row) inside the sparse ``data.M``.
        v_c_n: a constant current (m/s, NED), or
        gauss_markov: a :class:`uwsim.dynamics.currents.GaussMarkovCurrent` (exactly that
            class), whose segments :meth:`hand_over` gives the C side before each step;
        max_speed: divergence threshold.

    Raises NativeUnavailable when the library cannot be built or loaded.
    """

    GM_LOOKAHEAD = 16
    """Samples handed over at least per hand-over (fewer hand-overs; same path)."""

    def __init__(self, model, data, params, *, qvel, xmat, qfrc_passive, M_index,
                 v_c_n=(0.0, 0.0, 0.0), gauss_markov: GaussMarkovCurrent | None = None,
                 max_speed: float):
        if gauss_markov is not None and type(gauss_markov) is not GaussMarkovCurrent:
            raise NativeUnavailable(f"expected a GaussMarkovCurrent, found {type(gauss_markov).__name__}")
        lib = load()
        self._activate = lib.activate
        self._run = lib.run
        self.callback = lib.passive
        """The ctypes function pointer to pass to ``mujoco.set_mjcb_passive``."""
        self._data = data
        c = _Context()
        c.model = _address(model, "MjModel")
        c.data = _address(data, "MjData")
        c.qvel = _pointer(qvel)
        c.xmat = _pointer(xmat)
        c.qfrc_passive = _pointer(qfrc_passive)
        c.M = _pointer(data.M)
        c.M_index[:] = [int(i) for i in M_index]
        c.factorM = lib.factorM
        c.step = lib.step
        c.getState = lib.getState
        c.state_time = int(mujoco.mjtState.mjSTATE_TIME)
        c.max_speed = float(max_speed)
        self._theta = terms.pack_parameters(params)
        c.theta = self._theta.ctypes.data
        c.v_c_n[:] = np.asarray(v_c_n, dtype=float).tolist()
        self.gauss_markov = gauss_markov
        self.window = (math.inf, -math.inf)
        """(lo, hi): the samples handed over serve every time t with lo <= t / P < hi."""
        if gauss_markov is not None:
            c.gm_on = 1
            c.gm_period = gauss_markov.sample_period
            self._gm_buffer = np.zeros((2 * self.GM_LOOKAHEAD, 3))
            c.gm_x = self._gm_buffer.ctypes.data
            c.gm_n = 0
        self._ctx = c
        self._ctx_address = ctypes.addressof(c)
        self._model = model
        self._pointees = (model, data)  # alive as long as the context points into them

    @property
    def sample_period(self) -> float:
        """P (s) of the Gauss-Markov current (AttributeError without one)."""
        return self.gauss_markov.sample_period

    def hand_over(self, t_first: float, t_last: float) -> tuple[float, float]:
        """Give the C side the Gauss-Markov samples for every time in [t_first, t_last].

        For a physics step from t: ``t_first = t`` and ``t_last = t + dt`` (every
        integrator's stages lie in between: RK4's at t, t + dt/2, t + dt/2, t + dt).
        Hands over x_k0 ... x_k1 with k0 = floor(t_first / P) and k1 at least
        floor(t_last / P) + 2 (one segment to spare) and at least k0 + GM_LOOKAHEAD - 1,
        taken from :meth:`GaussMarkovCurrent.samples` (same generator, same order:
        the path is the Python callback's). Returns the new :attr:`window`; the
        caller hands over again when a step's [t, t + dt] leaves it. Raises
        ConfigError, as the current does, for a time before its present segment.
        """
        P = self.gauss_markov.sample_period
        k0 = segment_of(t_first, P)[0]
        k1 = max(segment_of(t_last, P)[0] + 2, k0 + self.GM_LOOKAHEAD - 1)
        x = self.gauss_markov.samples(k0, k1)
        n = len(x)
        c = self._ctx
        c.gm_n = 0  # nothing valid while the buffer changes
        if n > len(self._gm_buffer):
            self._gm_buffer = np.zeros((2 * n, 3))
            c.gm_x = self._gm_buffer.ctypes.data
        self._gm_buffer[:n] = x
        c.gm_k0 = float(k0)
        c.gm_n = n
        # segment k is served when k0 <= k <= k0 + n - 2; keep one to spare at the top
        self.window = (float(k0), float(k0 + n - 2))
        return self.window

    def forget_samples(self) -> None:
        """Drop the samples handed over (on reset: the current restarts)."""
        self._ctx.gm_n = 0
        self.window = (math.inf, -math.inf)

    def set_body_wrench(self, tau_b: np.ndarray) -> None:
        """Hold the commanded wrench tau_b (FRD, about the origin) in the context."""
        self._ctx.tau_cmd[:] = tau_b.tolist()

    @property
    def failed(self) -> bool:
        """True once the callback found |qvel| >= max_speed or a non-finite qvel, or
        (Gauss-Markov current) a stage time whose segment was not handed over."""
        return bool(self._ctx.failed)

    @property
    def failure(self) -> tuple[float, np.ndarray]:
        """(time, qvel) at which the failure was found."""
        return float(self._ctx.fail_time), np.array(self._ctx.fail_qvel)

    @property
    def segment_missing(self) -> bool:
        """True when the failure is a Gauss-Markov segment not handed over (not a divergence)."""
        return self._ctx.failed == 2

    def clear_failure(self) -> None:
        """Forget a divergence (on reset): the callback acts again."""
        self._ctx.failed = 0

    RUN_CHUNK = 4096
    """Most steps one C call takes: Python's signal handlers (Ctrl-C) run between calls."""

    def run(self, n: int, actuators: "NativeActuators | None" = None) -> int:
        """Up to n physics steps run in C, no Python between them (inside :meth:`installed`).

        With ``actuators``, each step first advances them (``uwsim_actuators_step``) at the
        velocity through the water at the step's start and holds their user's body wrench
        plus their wrench over the step. Returns the steps taken: fewer than n after a failed
        step, or (Gauss-Markov current) before a step whose samples are not handed over yet,
        which the caller hands over (:meth:`hand_over`) before calling again.
        """
        h = float(self._model.opt.timestep)
        act, user = (None, None) if actuators is None else (actuators.address, actuators.user_wrench_address)
        done = 0
        while done < n:
            chunk = min(n - done, self.RUN_CHUNK)
            taken = self._run(self._ctx_address, act, user, chunk, h)
            done += taken
            if taken < chunk:
                break
        return done

    @contextlib.contextmanager
    def installed(self):
        """Within the block the C callback is MuJoCo's passive callback and serves this context.

        Holds :data:`uwsim.plant.mjutil.CALLBACK_LOCK`; puts back the previous callback
        and context afterwards. Another MjData's calls go to the callback that was
        in the slot before (:func:`uwsim.plant.mjutil.water_callback`).
        """
        with CALLBACK_LOCK:
            previous_ctx = self._activate(self._ctx_address)
            try:
                with water_callback(self._data, self.callback):
                    yield
            finally:
                self._activate(previous_ctx)


class NativeActuators:
    """The compiled step of an :class:`uwsim.plant.actuators.ActuatorSet` (``actuators.c`` calling
    the generated ``uwsim_thruster_step`` and ``uwsim_fin_step`` of
    :mod:`uwsim.plant.actuator_kernel` for each actuator).

    The C code reads and writes the set's own arrays (commands, packed coefficients with the
    per-step constants and faults, states, the angles of attack and the wrench), so the set
    shows the compiled steps' results as its own, and commands and faults given to it are
    seen by the next compiled step. ``tau_user_b`` is the body wrench (FRD, 6 floats, held in
    place by its owner) applied besides theirs in :meth:`NativeHydro.run`.
    Raises NativeUnavailable when the library cannot be built or loaded.
    """

    def __init__(self, actuators, tau_user_b: np.ndarray):
        lib = load()
        self._step = lib.actuators_step
        self.actuators = a = actuators
        buffers = {"command": a._cmd, "t_theta": a._t_theta, "f_theta": a._f_theta, "x": a._x,
                   "delta": a._delta, "alpha": a._alpha, "wrench": a._wrench}
        c = _Actuators(n_thrusters=a.n_thrusters, n_fins=a.n_fins)
        for name, array in buffers.items():
            setattr(c, name, _pointer(array))
        self._ctx = c
        self.address = ctypes.addressof(c)
        self._tau_user_b = tau_user_b
        self.user_wrench_address = _pointer(tau_user_b)

    def step(self, dt: float, t: float, nu_r_b: np.ndarray) -> np.ndarray:
        """:meth:`ActuatorSet.step` in C: advance over [t, t + dt] at nu_r_b (FRD); the wrench."""
        a = self.actuators
        a.prepare_step(dt)
        nu_r = np.ascontiguousarray(nu_r_b, dtype=np.float64)
        self._step(self.address, float(t), nu_r.ctypes.data)
        self.finish(t + dt)
        return a._wrench

    def finish(self, t: float) -> None:
        """After compiled steps ending at time t (s): the set's state is of time t."""
        self.actuators._time = t
