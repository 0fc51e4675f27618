"""Encoding run.mcap's per-step protobuf messages: uwsim's batch encoder against the alternatives.

For a LAUV-like layout (4 fins, 5 actuators, 1 ship), batches of ``McapRecorder.batch_steps``
steps of random numbers are encoded by

- ``hand``: ``_StepMessages``' encoder (one byte gather per batch, a bytes format per message),
- ``sdk``: the foxglove SDK's ``foxglove.messages.FrameTransforms(...).encode()`` and
  ``PoseInFrame(...).encode()``, one message object tree per step,
- ``upb``: protobuf's own message classes (from the SDK's schemas) filled and serialised per step,

each on the two Foxglove topics (``/tf``, ``/vehicle/pose``, the only ones the SDK has types for),
and ``hand`` also on all seven per-step topics; with ``--baseline SRC`` (e.g. main's ``src``, whose
per-step topics are JSON) also that tree's ``_StepMessages.format`` of all seven (``json``). The variants run interleaved in one process; printed:
median microseconds per step and the median of the per-repeat ratios to ``hand`` (and of ``json``
to ``hand_all``). Every variant's
bytes decode to the same numbers (checked before timing).

    python benchmarks/bench_mcap_encoding.py [--repeats 21] [--batches 10] [--baseline SRC]
"""

from __future__ import annotations

import argparse
import importlib
import statistics
import sys
import time
from pathlib import Path

import numpy as np

from uwsim.app.mcap_proto import StepEncoder
from uwsim.app.recording import RecordLayout, SceneDescription, StepRecord, _StepMessages, length_delimited
from uwsim.app.records_read import message_class, to_dict
from uwsim.plant.geoms import Geom

sys.path.insert(0, str(Path(__file__).parent))
from _common import load_average  # noqa: E402

FOXGLOVE_TOPICS = ("/tf", "/vehicle/pose")


def lauv_like_batch(k: int, seed: int = 0):
    """``_StepMessages`` for a LAUV-like scene, and ``k`` steps' rows (flat) and encoded strings."""
    fin = Geom("fin", "box", (0.05, 0.01, 0.03), np.zeros(3), np.eye(3), (1, 1, 1, 1))
    fins = [(f"fin_{i}", fin, (-0.8, 0.1 * i, 0.0), (0.0, 0.0, 1.0)) for i in range(4)]
    scene = SceneDescription("lauv", [], np.zeros((0, 3)), [], [("ferry", fin)], fins=fins,
                             thrusters=[("propeller", (-1.0, 0, 0), (1, 0, 0))])
    rng = np.random.default_rng(seed)
    names = ("propeller", *(f"fin_{i}" for i in range(4)))
    records = [StepRecord(t=0.05 * j, eta=rng.normal(size=6), nu=rng.normal(size=6), nu_r=rng.normal(size=6),
                          wrench_b=rng.normal(size=6), current_n=rng.normal(size=3), actuator_names=names,
                          actuator_command=rng.normal(size=5), actuator_actual=rng.normal(size=5),
                          thrust=rng.normal(size=1), fin_angles=rng.normal(size=4),
                          ships={"ferry": (rng.normal(size=3), 0.1 * j)}) for j in range(k)]
    layout = RecordLayout.of(records[0], scene)
    steps = _StepMessages(layout, [(n, pivot, axis) for n, _, pivot, axis in fins])
    values = np.concatenate([layout.row(r) for r in records])
    fields = [(length_delimited(3, b"ok"), b"", length_delimited(8, b"{}"))] * k
    return steps, values, fields


class Variants:
    """The ways of encoding one batch; each returns the steps' messages (a list per step)."""

    def __init__(self, steps: _StepMessages, values: np.ndarray, fields: list):
        from foxglove import messages

        self.steps, self.values, self.fields, self.m = steps, values, fields, messages
        self.x = values.reshape(len(fields), steps.layout.width)
        self.ns = np.round(self.x[:, 0] * 1e9).astype(np.int64).tolist()
        topics = steps.topics()
        self.foxglove_encoder = StepEncoder({t: topics[t] for t in FOXGLOVE_TOPICS})
        self.classes = {name: message_class(f"foxglove.{name}", getattr(messages, name).get_schema().data)
                        for name in ("FrameTransforms", "PoseInFrame")}
        self.frames = self._frames()

    def _frames(self) -> list:
        """(parent, child, translation columns or constants, quaternion columns) of each transform."""
        lay, col, q = self.steps.layout, self.steps.layout.slices(), self.steps.layout.width
        eta = list(range(col["eta"].start, col["eta"].start + 3))
        out = [("world", "ned", (0.0, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0)), ("ned", "base_link", eta, range(q, q + 4))]
        for i, (name, pivot, _) in enumerate(self.steps.fins):
            out.append(("base_link", name, tuple(pivot), range(q + 4 * (1 + i), q + 4 * (2 + i))))
        for j, name in enumerate(lay.ships):
            s, r = col["ships"].start + 4 * j, q + 4 * (1 + lay.n_fins + j)
            out.append(("ned", name, list(range(s, s + 3)), range(r, r + 4)))
        return out

    def json_baseline(self, recording):
        """A function formatting the batch as ``recording`` (another tree's module) writes JSON."""
        lay = self.steps.layout
        layout = recording._Layout(lay.actuators, lay.n_fins, lay.n_thrust, lay.ships)
        steps = recording._StepMessages(layout, self.steps.fins)
        texts = [('"ok"', "null", "{}")] * len(self.fields)
        return lambda: [m for _, m, _ in steps.format(self.values, texts, 0)]

    def hand_all(self) -> list:
        return [m for _, m, _ in self.steps.encode(self.values, self.fields, 0)]

    def hand(self) -> list:
        return self.foxglove_encoder.encode(self.steps._numbers(self.x), self.ns, self.fields)

    @staticmethod
    def _pick(row, cols) -> dict:
        """{x, y, z[, w]}: the row's numbers at ``cols`` (ints) or the constants given."""
        return dict(zip("xyzw", (row[c] if isinstance(c, int) else c for c in cols)))

    def sdk(self) -> list:
        m, out = self.m, []
        for ns, row in zip(self.ns, self.steps._numbers(self.x).tolist()):
            stamp = m.Timestamp(sec=ns // 10**9, nsec=ns % 10**9)
            tfs = [m.FrameTransform(timestamp=stamp, parent_frame_id=p, child_frame_id=c,
                                    translation=m.Vector3(**self._pick(row, t)), rotation=m.Quaternion(**self._pick(row, r)))
                   for p, c, t, r in self.frames]
            _, _, t, r = self.frames[1]
            pose = m.PoseInFrame(timestamp=stamp, frame_id="ned", pose=m.Pose(
                position=m.Vector3(**self._pick(row, t)), orientation=m.Quaternion(**self._pick(row, r))))
            out.append([m.FrameTransforms(transforms=tfs).encode(), pose.encode()])
        return out

    def upb(self) -> list:
        transforms_cls, pose_cls, out = self.classes["FrameTransforms"], self.classes["PoseInFrame"], []
        for ns, row in zip(self.ns, self.steps._numbers(self.x).tolist()):
            sec, nsec = divmod(ns, 10**9)
            tree = transforms_cls()
            for p, c, t, r in self.frames:
                tf = tree.transforms.add(parent_frame_id=p, child_frame_id=c)
                tf.timestamp.seconds, tf.timestamp.nanos = sec, nsec
                tf.translation.x, tf.translation.y, tf.translation.z = self._pick(row, t).values()
                tf.rotation.x, tf.rotation.y, tf.rotation.z, tf.rotation.w = self._pick(row, r).values()
            pose = pose_cls(frame_id="ned")
            pose.timestamp.seconds, pose.timestamp.nanos = sec, nsec
            _, _, t, r = self.frames[1]
            pose.pose.position.x, pose.pose.position.y, pose.pose.position.z = self._pick(row, t).values()
            o = pose.pose.orientation
            o.x, o.y, o.z, o.w = self._pick(row, r).values()
            out.append([tree.SerializeToString(), pose.SerializeToString()])
        return out

    def check(self) -> None:
        """Every variant's /tf and /vehicle/pose decode to the same numbers as ``hand``'s (compared
        as floats: the SDK leaves out a -0.0 as proto3 does a zero, so it decodes as 0.0)."""
        decoded = {}
        for name in ("hand", "sdk", "upb"):
            steps = getattr(self, name)()
            decoded[name] = [(to_dict(self.classes["FrameTransforms"].FromString(tf)),
                              to_dict(self.classes["PoseInFrame"].FromString(p))) for tf, p in steps]
        hand_all = self.hand_all()
        assert [s[:2] for s in hand_all] == self.hand(), "hand: the two topics differ inside all seven"
        for name in ("sdk", "upb"):
            assert decoded[name] == decoded["hand"], f"{name} decodes to other numbers than hand"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=21)
    ap.add_argument("--batches", type=int, default=10, help="batches of 64 steps per timed repeat")
    ap.add_argument("--baseline", metavar="SRC", help="another tree's src folder whose per-step topics are JSON")
    args = ap.parse_args()
    variants = Variants(*lauv_like_batch(64))
    variants.check()
    functions = {n: getattr(variants, n) for n in ("hand", "sdk", "upb", "hand_all")}
    if args.baseline:
        from bench_step import load_before

        load_before(args.baseline)
        functions["json"] = variants.json_baseline(importlib.import_module("uwsim_before.app.recording"))
    names = tuple(functions)
    times = {n: [] for n in names}
    for _ in range(args.repeats):
        for n in names:
            f = functions[n]
            t0 = time.perf_counter()
            for _ in range(args.batches):
                f()
            times[n].append((time.perf_counter() - t0) / (64 * args.batches) * 1e6)
    print(f"load (1, 5, 15 min): ({load_average()})")
    print("| variant | topics | us per step (median) | / hand (median of per-repeat ratios) |")
    print("|---|---|---|---|")
    for n in names:
        ratio = statistics.median(a / b for a, b in zip(times[n], times["hand"]))
        topics = "all 7" if n in ("hand_all", "json") else "/tf, /vehicle/pose"
        print(f"| {n} | {topics} | {statistics.median(times[n]):.1f} | {ratio:.2f} |")
    if "json" in times:
        ratio = statistics.median(a / b for a, b in zip(times["json"], times["hand_all"]))
        print(f"all seven topics, json / hand_all (median of per-repeat ratios): {ratio:.2f}")


if __name__ == "__main__":
    main()
