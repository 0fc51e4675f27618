"""Run a scenario: the explicit loop joining plant, controller and recorders.

    state -> controller(t, eta, nu) -> command -> Simulator.step -> recorders

Whatever stops the run (the end, Ctrl-C or SIGTERM, a divergence, a controller
error, a record file that cannot be written), the records written so far are
closed properly, the plots drawn and ``summary.json`` says what happened. Signals
are only noted while the records close, the plots are drawn and the summary is
written, so these always finish.
``summary.json`` says ``"running"`` from the start of a run to its end (a run
killed outright leaves it so; ``uwsim repair`` then finishes its records).
"""

from __future__ import annotations

import errno
import math
import os
import platform
import signal
import sys
import threading
import time
import uuid
from contextlib import contextmanager, nullcontext, suppress
from dataclasses import asdict, replace
from pathlib import Path

import numpy as np

from .. import __version__
from ..dynamics import frames
from ..controllers import Command, ControlContext, ControllerInfo, Target, make_controller
from ..errors import ConfigError, SimulationDiverged, UwsimError
from ..plant.geoms import Geom
from .mcap_proto import PREDICTED_ETA_WIDTH
from .recording import (McapRecorder, RecordLayout, RerunRecorder, SceneDescription, StepRows, finite_or_null,
                        log_reference_path)
from .metrics import MissionMetrics
from .runfolder import RunFolder, claim_run_folder, write_json_atomic
from .scenario import Scenario, vehicle_radius
from ..dynamics.flow_forecast import FlowForecast
from .mission_metrics import TrafficMetrics
from .scenario_plant import ScenarioPlant
from .world import ships_positions_ne
from .render import chase_distance_m, vehicle_size_m


class ControllerFailed(UwsimError):
    """A controller raised or returned an unusable command."""


class _Decimator:
    """Keeps at most ``cap`` evenly spaced rows of a long series (memory stays flat)."""

    def __init__(self, cap: int = 4000):
        self.cap, self.stride, self.rows, self._n = cap, 1, [], 0

    def add(self, row):
        if self._n % self.stride == 0:
            self.rows.append(row)
            if len(self.rows) >= self.cap:
                self.rows = self.rows[::2]
                self.stride *= 2
        self._n += 1


class Run:
    """One scenario run writing into ``out_dir``."""

    def __init__(self, scenario: Scenario, out_dir: Path, *, source: str = "", progress: bool = True):
        self.scenario = scenario
        self.out_dir = Path(out_dir)
        self.source = source
        self.progress = progress
        s = scenario
        self.plant = ScenarioPlant(s)
        self.sim, self.ships = self.plant.sim, self.plant.ships
        self.controller = make_controller(s.control.controller, s.control.settings, file=source or None)
        self.targets = [Target(np.array(w.position), w.tolerance,
                               None if w.heading_deg is None else math.radians(w.heading_deg))
                        for w in s.waypoints]
        self.context = ControlContext(params=self.sim.params, dt=s.control.dt, targets=self.targets,
                                      ship_positions=lambda t: ships_positions_ne(self.ships, t),
                                      actuator_names=self.sim.actuators.names, actuators=self.sim.actuators,
                                      actuator_outputs=self._actuator_outputs,
                                      current_forecast=FlowForecast.from_spec(s.current),
                                      static_obstacles=tuple(o for o in s.obstacles if o.type != "ship"),
                                      vehicle_radius=vehicle_radius(s.vehicle),
                                      initial_eta=np.array(s.initial.eta, float))
        prepare = getattr(self.controller, "prepare", None)  # e.g. a plan made before the run: an
        if prepare is not None:  # infeasible one is a bad scenario (ConfigError, exit 2), not a run that fails
            prepare(self.context)
        # --- navigation hook (uwsim.navigation): sensors, filter, the controller's input ---
        self.navigation = None
        if s.navigation is not None:
            from ..navigation.loop import Navigation

            self.navigation = Navigation(s, self.sim)
        self.mission = MissionMetrics([w.position for w in s.waypoints], [w.tolerance for w in s.waypoints])
        self.traffic = TrafficMetrics(self.mission.progress, self.ships, self.context.static_obstacles)

    def _actuator_outputs(self) -> np.ndarray:
        """The actuators' outputs now: thrusts (N), then fin angles (rad)."""
        return np.concatenate([self.sim.thrusts, self.sim.fin_angles])

    def _scene_description(self) -> SceneDescription:
        obstacles = []
        for o in self.scenario.obstacles:
            if o.type != "ship":
                obstacles.append(Geom(o.name, o.type, tuple(o.size), np.array(o.position), np.eye(3),
                                      (0.4, 0.35, 0.3, 1.0)))
        ships = [(sh.name, Geom(f"{sh.name}_hull", "box", tuple(sh.half_size_mj), sh.box_center_n, np.eye(3),
                                (0.55, 0.55, 0.6, 1.0))) for sh in self.ships]
        waypoints = np.array([t.position_n for t in self.targets]).reshape(-1, 3)
        geoms = self.sim.body_geoms()
        fins = []
        for fin in self.sim.actuators.fins:
            name = self.sim.model.geom(fin.geom_id).name if fin.geom_id >= 0 else None
            plate = next((g for g in geoms if g.name == name), None)
            if plate is not None:  # drawn about its hinge, turned by the fin angle each step
                geoms.remove(plate)
                fins.append((fin.name, replace(plate, pos=np.zeros(3)), plate.pos, fin.hinge_b))
        thrusters = [(th.name, th.r_b, th.e_b) for th in self.sim.actuators.thrusters]
        return SceneDescription(self.scenario.vehicle, geoms, waypoints, obstacles, ships, fins, thrusters,
                                chase_distance_m(vehicle_size_m(self.sim)))

    def execute(self, folder: RunFolder | None = None) -> dict:
        """Run to the end (or until stopped), close the records, draw the plots and write the
        summary; returns it. ``folder`` is the claimed run folder (claimed here when None)."""
        claim = nullcontext(folder) if folder is not None else claim_run_folder(self.out_dir, field="out_dir")
        with claim, _StopSignals() as stop:
            return self._execute(stop, _TestHolds.from_env(self.out_dir))

    def _execute(self, stop: "_StopSignals", holds: "_TestHolds") -> dict:
        """The run proper: signals only set ``stop``'s flags, so nothing below is cut short."""
        s, sim = self.scenario, self.sim
        scene = self._scene_description()
        self._layout = RecordLayout(tuple(sim.actuators.names), len(sim.fin_angles),  # of every step's row (StepRows)
                                    len(scene.thrusters), tuple(name for name, _ in scene.ships))
        recorders = []
        self._steps = StepRows(self._layout, McapRecorder.batch_steps, McapRecorder.flush_seconds)  # for the records
        history = _Decimator()
        stats = {"solve_times": [], "fallbacks": 0, "path_length": 0.0, "energy": 0.0,
                 "time_to_target": None, "controller_statuses": {}}
        status, message = "completed", ""
        failed = None  # the record file that could not be written
        n_control = max(1, math.ceil(s.duration / s.control.dt - 1e-9))
        wall0 = time.perf_counter()
        bar = None
        info = ControllerInfo()
        self._write_summary(self._summary("running", "", stats, 0.0, None, stop))
        try:
            if s.outputs.mcap:
                with _writing(self.out_dir / "run.mcap"):
                    recorders.append(McapRecorder(self.out_dir / "run.mcap", scene, time_mode=s.outputs.time))
            if s.outputs.rrd:
                with _writing(self.out_dir / "run.rrd"):
                    recorders.append(RerunRecorder(self.out_dir / "run.rrd", scene,
                                                   recording_id=str(uuid.uuid4())))
            for rec in recorders:
                with _writing(rec.path):
                    rec.start(self._layout)
            self.plant.reset(s.initial.eta, s.initial.nu)
            with stop.interruptible(0.0):  # a reset that never returns is stopped like a call
                self.controller.reset(self.context)
            reference_path = getattr(self.controller, "reference_path", None)  # e.g. the plan controller's
            if reference_path is not None:
                t_ref, eta_ref = reference_path()
                for rec in recorders:
                    with _writing(rec.path):
                        log_reference_path(rec, t_ref, eta_ref)
            if self.navigation is not None:
                self.navigation.start()
            bar = _progress_bar(s.duration, self.progress)
            for k in range(n_control):
                stop.check()
                if s.end_on_mission_complete and self.mission.progress.completed:
                    message = f"mission complete at t = {self.mission.progress.times_s[-1]:.3f} s"
                    break
                t = sim.time
                ship_poses = self.plant.place_ships(t)
                eta, nu = sim.eta, sim.nu
                eta_c, nu_c = eta, nu
                if self.navigation is not None:  # --- navigation hook ---
                    self.navigation.step()
                    eta_c, nu_c = self.navigation.controller_input(eta, nu)
                command, info = self._control(t, eta_c, nu_c, stop)
                self._actuate(command, info)
                nu_r, current_n = sim.flow()
                wrench_b = sim.applied_wrench
                if recorders:  # a row only for records (a run with all outputs off builds none)
                    navigation = self.navigation.last if self.navigation is not None else None
                    if self._add_step(t, eta, nu, nu_r, wrench_b, current_n, info, ship_poses, navigation):
                        _log_steps(recorders, self._steps.take())
                history.add((t, eta, nu, wrench_b))
                self._account(stats, info, eta, nu, nu_r, wrench_b, t, ship_poses)
                self._advance(s.substeps, stop, lambda: holds.at("physics", k))
                if bar is not None:
                    bar.show(sim.time, time.perf_counter() - wall0)
        except (_Stopped, KeyboardInterrupt):
            status = "interrupted"
            message = f"interrupted by {stop.first or 'SIGINT'} at t = {sim.time:.3f} s"
        except StoppedInController as exc:
            status = "interrupted"
            message = f"interrupted by {stop.first} inside the controller call at t = {exc.t:.3f} s"
        except RecordWriteFailed as exc:  # e.g. a full disk: close the other records, keep what was written
            status, message, failed = "error", f"{exc} at t = {sim.time:.3f} s", exc.path
        except SimulationDiverged as exc:
            status, message = "diverged", str(exc)
        except ControllerFailed as exc:
            status, message = "controller_error", str(exc)
        except ConfigError as exc:  # e.g. open-loop commands that do not fit the vehicle
            status, message = "error", str(exc)
        except Exception as exc:  # a bug or bad input: still leave readable records
            status, message = "error", f"{type(exc).__name__}: {exc}"
        finally:
            stop.phase = "close"
            if bar is not None:
                bar.close()
            holds.at("close")
            try:
                final_eta = self._final_record([rec for rec in recorders if rec.path != failed], history, status, info)
            except RecordWriteFailed as exc:  # the last steps' records: as in the loop
                final_eta = None
                if status == "completed":
                    status, message = "error", f"{exc} at t = {sim.time:.3f} s"
            except Exception as exc:  # the records up to here still get closed below
                final_eta = None
                if status == "completed":
                    status, message = "error", f"logging the final state failed: {type(exc).__name__}: {exc}"
            for rec, exc in _close_records(recorders):  # a bug in one: the others still close, the summary is written
                if status == "completed":
                    status, message = "error", (str(exc) if isinstance(exc, RecordWriteFailed) else
                                                f"closing {rec.path.name} failed: {type(exc).__name__}: {exc}")
        wall = time.perf_counter() - wall0
        stop.phase = "plots"
        holds.at("plots")
        plots = self._plots(history.rows)
        stop.phase = "summary"
        summary = self._summary(status, message, stats, wall, final_eta, stop)
        summary["plots"] = plots
        self._write_summary(summary)
        return summary

    def _advance(self, n: int, stop: "_StopSignals", after_first_chunk) -> None:
        """``n`` physics steps in chunks of PHYSICS_CHUNK, looking at the stop flag between chunks
        (a control period of very many physics steps still stops within one chunk)."""
        done = 0
        while done < n:
            chunk = min(PHYSICS_CHUNK, n - done)
            self.sim.step(chunk)
            if done == 0:
                after_first_chunk()
            done += chunk
            if done < n:
                stop.check()

    def _plots(self, rows) -> dict:
        """Draw the plots (all of them, whatever signal arrives); what was written, or why not."""
        if not self.scenario.outputs.plots:
            return {"written": [], "error": None}
        from .plots import write_plots

        try:
            written = write_plots(self.out_dir, rows, self.targets, scenario=self.scenario)
            written += getattr(self.controller, "write_plots", lambda out: [])(self.out_dir)  # e.g. plan vs run
        except Exception as exc:  # the records are closed already: say what failed, keep the run's status
            return {"written": [], "error": f"{type(exc).__name__}: {exc}"}
        if self.navigation is not None:  # --- navigation hook ---
            from ..navigation.plots import write_navigation_plot

            try:
                written.append(write_navigation_plot(self.out_dir, self.navigation.history, title=self.scenario.name))
            except Exception as exc:
                return {"written": [p.name for p in written], "error": f"navigation plot: {type(exc).__name__}: {exc}"}
        return {"written": [p.name for p in written], "error": None}

    def _write_summary(self, summary: dict) -> None:
        """summary.json, whole or not at all; a full disk is RecordWriteFailed naming it (a run that
        failed, exit 1), any other OSError goes up as it is (an unwritable folder: bad input)."""
        path = self.out_dir / "summary.json"
        try:
            write_json_atomic(path, finite_or_null(summary), indent=2, allow_nan=False, default=_json_default)
        except OSError as exc:
            if exc.errno == errno.ENOSPC:
                raise RecordWriteFailed(path, os.strerror(exc.errno)) from exc
            raise

    def _control(self, t, eta, nu, stop: "_StopSignals") -> tuple[Command, ControllerInfo]:
        t0 = time.perf_counter()
        try:
            with stop.interruptible(t):
                command, info = self.controller(t, eta.copy(), nu.copy())
        except Exception as exc:
            raise ControllerFailed(f"controller '{self.scenario.control.controller}' raised at t = {t:.3f} s: "
                                   f"{type(exc).__name__}: {exc}") from exc
        if not info.solve_time:
            info.solve_time = time.perf_counter() - t0
        wrench = np.zeros(6) if command.wrench_b is None else np.asarray(command.wrench_b, dtype=float)
        if wrench.shape != (6,) or not np.all(np.isfinite(wrench)):
            raise ControllerFailed(f"controller returned an invalid wrench {wrench.tolist()} at t = {t:.3f} s")
        command.wrench_b = wrench
        if info.predicted_eta is not None and len(info.predicted_eta):
            shape = np.shape(info.predicted_eta)
            if len(shape) != 2 or shape[1] != PREDICTED_ETA_WIDTH:
                raise ControllerFailed(f"controller returned a predicted path of shape {shape} at t = {t:.3f} s; "
                                       "expected rows of 6 numbers (eta: x, y, z, phi, theta, psi)")
        if command.actuators is not None:
            u = np.asarray(command.actuators, dtype=float)
            n = self.sim.actuators.n
            if u.shape != (n,) or not np.all(np.isfinite(u)):
                raise ControllerFailed(f"controller returned actuator commands {u.tolist()} at t = {t:.3f} s; "
                                       f"expected {n} finite values ({', '.join(self.sim.actuators.names)})")
            command.actuators = u
        return command, info

    def _actuate(self, command: Command, info: ControllerInfo) -> None:
        """The command to the plant through the scenario's allocator (:meth:`ScenarioPlant.actuate`)."""
        result = self.plant.actuate(command, self.scenario.control.allocator)
        if result is not None:
            info.extra["allocation_unmet"] = list(result.unmet)

    def _add_step(self, t, eta, nu, nu_r, wrench_b, current_n, info, ship_poses, navigation) -> bool:
        """The step for the records (its row in the run's layout, the rest read straight from the
        plant); True when the steps gathered are due to the recorders (:meth:`StepRows.add`)."""
        return self._steps.add(t, info, eta, nu, nu_r, wrench_b, current_n, self.sim.actuator_record_parts(),
                               ship_poses, navigation)

    def _account(self, stats, info, eta, nu, nu_r, wrench_b, t, ship_poses):
        stats["solve_times"].append(info.solve_time)
        stats["controller_statuses"][info.status] = stats["controller_statuses"].get(info.status, 0) + 1
        if info.status not in ("ok", "optimal"):
            stats["fallbacks"] += 1
        dt = self.scenario.control.dt
        stats["path_length"] += math.hypot(*nu[:3]) * dt  # |R_nb nu_1| = |nu_1|: a rotation keeps lengths
        stats["energy"] += abs(float(wrench_b @ nu_r)) * dt
        self.mission.add(t, eta, self.sim.fin_angles)  # updates the waypoint progress the traffic reads
        self.traffic.update(t, eta, nu_r, ship_poses)
        if self.targets and stats["time_to_target"] is None:
            goal = self.targets[-1]
            if np.linalg.norm(eta[:3] - goal.position_n) <= goal.tolerance:
                stats["time_to_target"] = t

    def _final_record(self, recorders, history, status, info) -> np.ndarray | None:
        """Hand the recorders the steps not yet handed, with the state the run ended in (if it is
        still a valid state); its eta, or None."""
        sim, steps = self.sim, self._steps
        eta, nu = sim.eta, sim.nu
        final = status != "diverged" and bool(np.all(np.isfinite(eta)) and np.all(np.isfinite(nu)))
        try:
            if final:
                ships, (nu_r, current_n), wrench_b = self.plant.place_ships(sim.time), sim.flow(), sim.applied_wrench
                if recorders:
                    self._add_step(sim.time, eta, nu, nu_r, wrench_b, current_n, info, ships, None)
                history.add((sim.time, eta, nu, wrench_b))
        finally:  # the steps gathered before, even when the final state cannot be read
            if recorders and steps.n:
                _log_steps(recorders, steps.take(), last=True)
        return eta if final else None

    def _summary(self, status, message, stats, wall, final_eta, stop: "_StopSignals") -> dict:
        import mujoco

        s, sim = self.scenario, self.sim
        solve = np.array(stats["solve_times"]) if stats["solve_times"] else np.zeros(1)
        metrics = {
            "sim_time_s": sim.time,
            "wall_time_s": wall,
            "real_time_factor": sim.time / wall if wall > 0 else None,
            "path_length_m": stats["path_length"],
            "energy_proxy_J": stats["energy"],
            "time_to_target_s": stats["time_to_target"],
            "controller": {
                "solve_time_median_ms": 1e3 * float(np.median(solve)),
                "solve_time_p99_ms": 1e3 * float(np.percentile(solve, 99)),
                "solve_time_max_ms": 1e3 * float(solve.max()),
                "fallbacks": stats["fallbacks"],
                "statuses": stats["controller_statuses"],
            },
            **self.mission.result(),  # seed 003's metrics (uwsim.app.metrics)
        }
        plan_metrics = getattr(self.controller, "summary_metrics", dict)()  # e.g. the plan controller's
        if plan_metrics:
            metrics["plan"] = plan_metrics
        metrics["mission"] = self.traffic.summary()
        if final_eta is not None:
            metrics["final_eta"] = final_eta.tolist()
            metrics["final_euler_deg"] = np.degrees(final_eta[3:]).tolist()
            if self.targets:
                goal = self.targets[-1]
                metrics["final_position_error_m"] = float(np.linalg.norm(final_eta[:3] - goal.position_n))
                if goal.heading is not None:
                    metrics["final_heading_error_deg"] = float(
                        np.degrees(abs(frames.wrap_angle(final_eta[5] - goal.heading))))
            metrics["final_roll_pitch_deg"] = np.degrees(final_eta[3:5]).tolist()
        if self.navigation is not None:  # --- navigation hook ---
            mission = np.array([s.initial.position[:2]] + [t.position_n[:2] for t in self.targets])
            metrics["navigation"] = self.navigation.metrics(mission)
        return {
            "scenario": asdict(s),
            "scenario_file": self.source,
            "status": status,
            "message": message,
            "stopped_by": stop.first if status == "interrupted" else None,
            "signals": list(stop.received),
            "pid": os.getpid(),
            "seed": s.seed,
            # water and actuators (and a compiled controller's QPs): "compiled" or "python", and why
            "compute_paths": {**sim.compute_paths, **getattr(self.controller, "compute_paths", {})},
            "versions": {"uwsim": __version__, "mujoco": mujoco.__version__, "numpy": np.__version__,
                         "python": sys.version.split()[0], "platform": platform.platform()},
            "metrics": metrics,
            **({"navigation_nees": self.navigation.nees_series()} if self.navigation is not None else {}),
        }


class RecordWriteFailed(UwsimError):
    """A record file could not be written (a full disk, an I/O error); ``path`` names it."""

    def __init__(self, path: Path, reason: str):
        super().__init__(f"cannot write {path}: {reason}")
        self.path = Path(path)


def _write_reason(exc: Exception, free_bytes: int) -> str:
    """Why a write failed: the system's words for an OSError (``No space left on device``), else the
    writer's own message (the MCAP and Rerun writers raise RuntimeError, the MCAP one without the
    OS error: "attempted another write after a write method failed"), then whether the disk is
    full (``free_bytes``: what the file system has left for this user)."""
    if isinstance(exc, OSError) and exc.errno is not None:
        return os.strerror(exc.errno)
    return str(exc) + ("; no space left on device" if free_bytes == 0 else "")


@contextmanager
def _writing(path: Path):
    """Writing the record file ``path``: any failure of the writer becomes RecordWriteFailed naming it."""
    try:
        yield
    except (OSError, RuntimeError) as exc:
        raise _write_failed(path, exc) from exc


def _write_failed(path: Path, exc: Exception) -> RecordWriteFailed:
    """The RecordWriteFailed of the writer's failure ``exc`` on the record file ``path``."""
    return RecordWriteFailed(path, _write_reason(exc, _free_bytes(Path(path).parent)))


def _free_bytes(folder: Path) -> int | None:
    """Bytes an ordinary user may still write on ``folder``'s file system (None: cannot tell)."""
    try:
        st = os.statvfs(folder)
    except OSError:
        return None
    return st.f_bavail * st.f_frsize


def _close_records(recorders) -> list:
    """Close every record, those that finish in the background (``begin_close``, ``end_close``:
    Rerun's file sink writes while the MCAP file closes) begun first; (recorder, exception) of each
    failure (a writer's as RecordWriteFailed), in order."""
    background = [rec for rec in recorders if hasattr(rec, "begin_close")]
    calls = ([(rec, rec.begin_close) for rec in background] + [(rec, rec.close) for rec in recorders
                                                               if rec not in background]
             + [(rec, rec.end_close) for rec in background])
    failures = []
    for rec, call in calls:
        try:
            with _writing(rec.path):
                call()
        except Exception as exc:
            failures.append((rec, exc))
    return failures


def _log_steps(recorders, steps, *, last: bool = False) -> None:
    """The steps gathered (a StepBatch) to every recorder, even after one failed; then the first
    failure is raised, a writer's as RecordWriteFailed (:func:`_writing`). With ``last`` (the run's
    last steps), those that finish in the background (:func:`_close_records`) take them first and
    begin closing at once, so that their file sinks write while the others encode these steps; a
    failure to begin is left to :func:`_close_records`, whose begin_close raises it again."""
    background = [rec for rec in recorders if last and hasattr(rec, "begin_close")]
    failed = None
    for rec in background + [rec for rec in recorders if rec not in background]:
        try:
            with _writing(rec.path):
                rec.log_steps(steps)
        except Exception as exc:
            failed = failed or exc
        else:
            if rec in background:
                with suppress(Exception):  # reported as a close failure, as when begun at the close
                    rec.begin_close()
    if failed is not None:
        raise failed


class _Stopped(Exception):
    """Raised by the run loop itself when a stop signal was received."""


class StoppedInController(BaseException):
    """Raised by the signal handler inside a controller call that a stop did not end: a second
    stop signal during one call. A BaseException, so a controller's ``except Exception`` (or the
    runner's own wrapping of controller errors) does not swallow it."""

    def __init__(self, t: float):
        super().__init__(f"stopped inside the controller call at t = {t:.3f} s")
        self.t = t


STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)
PHYSICS_CHUNK = 1000
"""Physics steps between two looks at the stop flag within one control period."""


class _StopSignals:
    """SIGINT and SIGTERM become requests to stop, for the whole run and its close.

    The handler only notes the signal (and the phase of the run it came in); the run loop
    stops at its next look (``check``: each control step, every PHYSICS_CHUNK physics steps).
    The one exception is a controller call that does not return (a user controller looping
    for ever in Python; a loop inside compiled code holding the GIL runs no handler at all): a stop signal arriving inside it (``interruptible``) when one
    has already arrived raises :class:`StoppedInController` there. No signal ever raises
    inside a recorder, the close of the records, the plots or the summary, so these always
    finish. Only the main thread can own signal handlers: in
    another thread nothing is installed (and Ctrl-C goes to the main thread).
    """

    def __init__(self):
        self.received: list[dict] = []  # {"signal": "SIGINT", "during": "run" | "close" | "plots" | "summary"}
        self.phase = "run"
        self._previous = {}
        self._controller_t: float | None = None  # sim time of the controller call in progress

    def __enter__(self) -> "_StopSignals":
        if threading.current_thread() is threading.main_thread():
            for sig in STOP_SIGNALS:
                self._previous[sig] = signal.signal(sig, self._handle)
        return self

    def __exit__(self, *exc) -> None:
        for sig, previous in self._previous.items():
            signal.signal(sig, previous)
        self._previous = {}

    def _handle(self, signum, frame):
        self.received.append({"signal": signal.Signals(signum).name, "during": self.phase})
        if self._controller_t is not None and len(self.received) > 1:
            t, self._controller_t = self._controller_t, None
            raise StoppedInController(t)

    @contextmanager
    def interruptible(self, t: float):
        """A controller call at sim time ``t``: a second stop signal inside it raises there."""
        self._controller_t = t
        try:
            yield
        finally:
            self._controller_t = None

    @property
    def first(self) -> str | None:
        """The name of the first stop signal received, or None."""
        return self.received[0]["signal"] if self.received else None

    def check(self) -> None:
        """Raise _Stopped when a stop signal has arrived."""
        if self.received:
            raise _Stopped


class _TestHolds:
    """Test-only pauses at chosen moments, so a test can send a signal exactly there.

    ``UWSIM_TEST_HOLD="physics:3,close"`` pauses after the first chunk of physics of control
    step 3, and before the records close (other moments: ``plots``). At each, the run writes
    ``<run folder>/.hold-<moment>`` and waits until the test removes it (at most 120 s).
    """

    def __init__(self, out_dir: Path, spec: str):
        self.out_dir = out_dir
        self._pending = {item.strip() for item in spec.split(",") if item.strip()}

    @classmethod
    def from_env(cls, out_dir: Path) -> "_TestHolds":
        return cls(out_dir, os.environ.get("UWSIM_TEST_HOLD", ""))

    def at(self, moment: str, step: int | None = None) -> None:
        if not self._pending:
            return
        key = moment if step is None else f"{moment}:{step}"
        if key not in self._pending:
            return
        self._pending.discard(key)
        marker = self.out_dir / f".hold-{moment}"
        marker.write_text(key)
        deadline = time.monotonic() + 120.0
        while marker.exists() and time.monotonic() < deadline:
            time.sleep(0.01)
        marker.unlink(missing_ok=True)


class _Progress:
    """A tqdm bar of sim time with the real-time factor, redrawn at most 4 times a second."""

    def __init__(self, duration: float):
        from tqdm import tqdm

        self.duration = duration
        self._bar = tqdm(total=round(duration, 3), file=sys.stderr, mininterval=0.25, dynamic_ncols=True,
                         bar_format="{l_bar}{bar}| {n:.1f}/{total:.1f} s sim [{elapsed}{postfix}]")
        self._last = 0.0

    def show(self, sim_time: float, wall: float):
        if wall - self._last < 0.25 and sim_time < self.duration:
            return
        self._last = wall
        self._bar.n = round(min(sim_time, self.duration), 3)
        self._bar.set_postfix_str(f"{sim_time / max(wall, 1e-9):.1f}x real time", refresh=False)
        self._bar.refresh()

    def close(self):
        self._bar.close()


def _progress_bar(duration: float, enabled: bool) -> _Progress | None:
    return _Progress(duration) if enabled else None


def _json_default(x):
    if isinstance(x, (np.floating, np.integer)):
        return x.item()
    if isinstance(x, np.ndarray):
        return finite_or_null(x.tolist())
    raise TypeError(f"not JSON serialisable: {type(x).__name__}")


def run_scenario(scenario: Scenario, out_dir: Path, *, source: str = "", progress: bool = True,
                 folder: RunFolder | None = None) -> dict:
    """Build and execute a run; returns the summary written to ``out_dir/summary.json``.

    ``folder``: ``out_dir`` already claimed (``runfolder.claim_run_folder``); claimed here when None.
    """
    if not isinstance(scenario, Scenario):
        raise ConfigError("expected a uwsim.app.scenario.Scenario", field="scenario")
    return Run(scenario, out_dir, source=source, progress=progress).execute(folder)
