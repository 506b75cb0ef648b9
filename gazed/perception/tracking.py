"""Face tracks by IoU: stable ids while a face stays in view, tracks that end when it leaves.

The reference Light-ASD pipeline's rule (spec, "Face crops" 1): a detection
joins the track whose last box it overlaps with IoU > `iou_threshold` (0.5);
a track survives up to `max_missing` frames (10) without a detection and then
ends; boxes are linearly interpolated over the frames between detections.
Frames are indices on the 25 fps time line. The tracker is pure (no images):
detections may come from every frame or from every n-th frame, and
`boxes_at(frame)` answers for any frame inside a track, interpolating
between detections and holding the last box after the newest one.

With a head-mounted camera every face moves in the picture when the head
turns. An optional `warp(box, from_frame, to_frame)` says where a box seen
at one frame would be seen at another (from the measured head poses,
`gazed.camera_geometry`): matching then compares a detection with where each
track's face should be now, held and interpolated boxes follow the turn, and
a track keeps its id through the head's move.
"""

from __future__ import annotations

from bisect import bisect_right
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field

import numpy as np

from gazed import paper
from gazed.perception.faces import Box, Detection, iou

Warp = Callable[[Box, int, int], Box]   # (box seen at frame a, a, b) -> where it is seen at frame b


@dataclass
class Track:
    id: int
    frames: list[int] = field(default_factory=list)     # frames with a detection, increasing
    boxes: list[Box] = field(default_factory=list)
    scores: list[float] = field(default_factory=list)
    ended: bool = False

    @property
    def first(self) -> int:
        return self.frames[0]

    @property
    def last(self) -> int:
        return self.frames[-1]

    def __len__(self) -> int:
        """Frames spanned, first to last detection inclusive."""
        return self.last - self.first + 1 if self.frames else 0

    def box_at(self, frame: int, hold: int = 0, warp: Warp | None = None) -> Box | None:
        """Interpolated box at `frame`; the last box for up to `hold` frames after the last detection.
        With `warp`, boxes are first carried to `frame`'s view (see the module doc)."""
        if not self.frames or frame < self.first or frame > self.last + hold:
            return None
        if frame >= self.last:
            b = self.boxes[-1]
            return b if warp is None or frame == self.last else warp(b, self.last, frame)
        j = bisect_right(self.frames, frame)
        f0, f1 = self.frames[j - 1], self.frames[j]
        if f0 == frame:
            return self.boxes[j - 1]
        w = (frame - f0) / (f1 - f0)
        b0, b1 = self.boxes[j - 1], self.boxes[j]
        if warp is not None:
            b0, b1 = warp(b0, f0, frame), warp(b1, f1, frame)
        return tuple(float(a + (b - a) * w) for a, b in zip(b0, b1))  # type: ignore[return-value]

    def box_or_first(self, frame: int, hold: int = 0, warp: Warp | None = None) -> Box:
        """`box_at`, or before the track began its first box (carried to `frame` with `warp`)."""
        b = self.box_at(frame, hold, warp)
        if b is not None:
            return b
        if frame < self.first and warp is not None:
            return warp(self.boxes[0], self.first, frame)
        return self.boxes[0] if frame < self.first else self.boxes[-1]

    def dense(self) -> tuple[np.ndarray, np.ndarray]:
        """Every frame first..last and its (interpolated) box: (frames (T,), boxes (T, 4))."""
        return interpolate(self.frames, self.boxes)


def interpolate(frames: Sequence[int], boxes: Sequence[Sequence[float]]) -> tuple[np.ndarray, np.ndarray]:
    """Linear interpolation of boxes over the missing frames between detections."""
    f = np.asarray(frames, dtype=np.int64)
    b = np.asarray(boxes, dtype=np.float64).reshape(-1, 4)
    if len(f) == 0:
        return f, b
    out_f = np.arange(f[0], f[-1] + 1)
    out_b = np.stack([np.interp(out_f, f, b[:, k]) for k in range(4)], axis=1)
    return out_f, out_b


class IouTracker:
    """Greedy IoU linking of per-frame detections into tracks with stable ids."""

    def __init__(self, iou_threshold: float = paper.ASD_TRACK_IOU,
                 max_missing: int = paper.ASD_MAX_MISSING_FRAMES) -> None:
        self.iou_threshold = iou_threshold
        self.max_missing = max_missing
        self._active: list[Track] = []
        self._ended: list[Track] = []
        self._next_id = 0
        self.frame = -1  # the newest frame seen

    @property
    def active(self) -> list[Track]:
        return list(self._active)

    @property
    def tracks(self) -> list[Track]:
        """Every track so far, ended ones included, by id."""
        return sorted(self._ended + self._active, key=lambda t: t.id)

    def update(self, frame: int, detections: Iterable[Detection], warp: Warp | None = None) -> list[Track]:
        """Add the detections of `frame` (frames must increase); returns the tracks still alive.
        With `warp`, each track is compared where its last box would be seen at `frame`."""
        if frame <= self.frame:
            raise ValueError(f"frame {frame} is not after frame {self.frame}")
        self.frame = frame
        still = []
        for t in self._active:
            if frame - t.last > self.max_missing:
                t.ended = True
                self._ended.append(t)
            else:
                still.append(t)
        self._active = still
        dets = list(detections)
        last = [t.boxes[-1] if warp is None else warp(t.boxes[-1], t.last, frame) for t in self._active]
        pairs = sorted(
            ((iou(last[ti], d.box), ti, di) for ti in range(len(self._active)) for di, d in enumerate(dets)),
            reverse=True)
        used_t, used_d = set(), set()
        for ov, ti, di in pairs:
            if ov <= self.iou_threshold:
                break
            if ti in used_t or di in used_d:
                continue
            used_t.add(ti)
            used_d.add(di)
            t = self._active[ti]
            t.frames.append(frame)
            t.boxes.append(tuple(map(float, dets[di].box)))
            t.scores.append(dets[di].score)
        for di, d in enumerate(dets):
            if di not in used_d:
                self._active.append(Track(self._next_id, [frame], [tuple(map(float, d.box))], [d.score]))
                self._next_id += 1
        return self.active

    def finish(self) -> list[Track]:
        """End every track (end of a file); returns all tracks by id."""
        for t in self._active:
            t.ended = True
        self._ended += self._active
        self._active = []
        return self.tracks

    def boxes_at(self, frame: int, warp: Warp | None = None) -> dict[int, Box]:
        """Boxes of the tracks alive at `frame` (interpolated, or held after their newest detection)."""
        out = {}
        for t in self._active:
            b = t.box_at(frame, hold=self.max_missing, warp=warp)
            if b is not None:
                out[t.id] = b
        for t in self._ended:
            b = t.box_at(frame, warp=warp)
            if b is not None:
                out[t.id] = b
        return out

    def prune(self, before: int) -> None:
        """Forget detections older than `before` (keeping each live track's newest) and old ended tracks."""
        self._ended = [t for t in self._ended if t.last >= before]
        for t in self._active:
            k = bisect_right(t.frames, before - 1)
            k = min(k, len(t.frames) - 1)
            if k > 0:
                # keep one detection before `before` so interpolation up to it still works
                k -= 1
                del t.frames[:k], t.boxes[:k], t.scores[:k]


def track_file(detections: Sequence[tuple[int, list[Detection]]], iou_threshold: float = paper.ASD_TRACK_IOU,
               max_missing: int = paper.ASD_MAX_MISSING_FRAMES,
               min_frames: int = paper.ASD_MIN_TRACK_FRAMES) -> list[Track]:
    """Offline: link all detections of a file; keep tracks longer than `min_frames`, ids renumbered 0.."""
    tracker = IouTracker(iou_threshold, max_missing)
    for frame, dets in detections:
        tracker.update(frame, dets)
    kept = [t for t in tracker.finish() if len(t) > min_frames]
    for k, t in enumerate(kept):
        t.id = k
    return kept
