"""The `--record FILE.jsonl` writer: one JSON object per line.

`Recorder` owns the file; `RecordWriter` is the daemon's observer that turns
its events into the record's lines (docs/daemon.md, "--record"; read back by
`gazed.evaluation.record`). Lines are buffered by the file object and flushed
at every status tick and on exit, so a run that is stopped by a signal still
leaves a complete file.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any, TextIO

from gazed.daemon import events as ev
from gazed.daemon.observer import Observer
from gazed.errors import GazedError
from gazed.paths import check_output_file


class Recorder:
    """The record file: opened once every input is good, discarded if left empty."""

    def __init__(self, path: str | Path | None) -> None:
        self.path = Path(path) if path else None
        self._f: TextIO | None = None
        self.opened = False                 # only a file this run opened may be discarded
        self.lines = 0

    def check(self) -> None:
        """Fail early, without touching an existing file, if the record cannot be written."""
        if self.path is not None:
            check_output_file(self.path, "--record")

    def open(self) -> None:
        if self.path is None:
            return
        try:
            self._f = open(self.path, "w", encoding="utf-8", buffering=1 << 16)
            self.opened = True
        except OSError as err:
            raise GazedError(f"--record {self.path}: cannot be written ({err.strerror or err})") from None

    def write(self, t: float, type_: str, **fields: Any) -> None:
        if self._f is None:
            return
        self._f.write(json.dumps({"t": round(t, 4), "type": type_, **fields}) + "\n")
        self.lines += 1

    def flush(self) -> None:
        if self._f is not None:
            self._f.flush()

    def close(self) -> None:
        if self._f is not None:
            self._f.flush()
            self._f.close()
            self._f = None

    def discard_if_empty(self) -> None:
        """A run that failed before recording anything leaves no empty file behind."""
        self.close()
        if self.path is not None and self.opened and self.lines == 0:
            try:
                self.path.unlink()
            except OSError:
                pass


def _pair(a: float, b: float) -> list[float]:
    return [round(a, 2), round(b, 2)]


class RecordWriter(Observer):
    """Writes the record's lines from the daemon's events, in the order they happen."""

    def __init__(self, recorder: Recorder) -> None:
        self.recorder = recorder

    def on_scored(self, e: ev.Scored) -> None:
        self.recorder.write(e.snapshot_t, "faces", faces=[
            {"id": int(f.track_id), "box": [round(float(v), 1) for v in f.box], "score": round(float(f.score), 3),
             "decision": round(d, 3),
             **({} if f.fresh else {"fresh": False}),
             **({} if f.heard else {"heard": False})}
            for f, d in zip(e.faces, e.decisions)], **({"moved": True} if e.moved else {}))
        if e.people is not None:
            self.recorder.write(e.snapshot_t, "people", people=list(e.people))

    def on_fixation(self, e: ev.Fixation) -> None:
        c = e.choice
        face_id = int(c.face_id)
        said = {**({"how": c.how} if c.how else {}), **({"why": c.why} if c.why else {}),
                **({"person": int(c.person_id)} if c.person_id is not None else {})}
        self.recorder.write(e.t, "fixation", face_id=face_id, yaw=round(c.yaw, 2), pitch=round(c.pitch, 2), **said)
        if e.outcome == "skip":
            self.recorder.write(e.t, "move", event="skip", face_id=face_id)

    def on_move_started(self, e: ev.MoveStarted) -> None:
        start: dict[str, Any] = {"face_id": e.face_id, "controller": e.controller,
                                 "from": _pair(*e.start), "to": _pair(*e.target)}
        if e.trajectory is not None:
            start["trajectory"] = {"fps": e.fps, "yaw": [round(float(v), 2) for v in e.trajectory[:, 0]],
                                   "pitch": [round(float(v), 2) for v in e.trajectory[:, 1]]}
        if e.draw_seed is not None:
            start["draw_seed"] = e.draw_seed
        self.recorder.write(e.t, "move", event="start", **start)

    def on_move_ended(self, e: ev.MoveEnded) -> None:
        if not e.started:
            return
        end = {"stopped": e.stopped} if e.stopped else {"aborted": e.aborted} if e.aborted else {}
        self.recorder.write(e.t, "move", event="end", **end)

    def on_joints(self, e: ev.Joints) -> None:
        if e.t is not None:
            self.recorder.write(e.t, "joints", yaw=round(e.yaw, 3), pitch=round(e.pitch, 3))

    def on_operator(self, e: ev.Operator) -> None:
        self.recorder.write(e.t, "operator", action=e.action, **e.fields)

    def on_status(self, e: ev.Status) -> None:
        self.recorder.flush()

    def on_stopped(self, e: ev.Stopped) -> None:
        self.recorder.close()
