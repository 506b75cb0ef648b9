"""One call scores a buffer: `SpeakerScorer.score(snapshot) -> [FaceScore]`.

The daemon calls it every 0.5 s (from a worker thread) with the last 1 s of
frames and audio. It is stateful across calls, so a call costs what is new:

1. the frames go onto the 25 fps grid by their timestamps (`resample.grid`);
   a grid frame keeps its index from call to call;
2. faces are detected only on new grid frames, and only on some of them: the
   newest, and going back every `faces.detect_every` frames (default 13: one
   detection per tick) -- tracked faces are re-found in a region around
   their last box (`faces.FaceFinder`), new faces by a rotating full-range scan;
3. the IoU tracker links them; boxes between detections are interpolated;
4. crops follow the spec's protocol with the causal median (`crops.smooth_causal`);
   a frame's crop is cached and recomputed only when its smoothed box changes
   (i.e. while it is one of the 6 newest frames of its track);
5. MFCC of the buffer's audio, once per call;
6. the ONNX Light-ASD (`asd_model.StreamingScorer`): audio encoder once, all
   faces as one batch (reusing the previous call's per-frame visual work exists
   in `ReusingScorer` in studies/asd_model.py and is not used here: it changes
   the scores, see the README).

With a head-mounted camera the snapshot carries the head's pose at each frame;
every box is then carried between frames by the head's rotation
(`camera_geometry.pose_homography`) before it is compared, held or
interpolated, so tracks keep their ids through the head's own moves. A track
the head's turn has carried out of the picture (its box's centre outside) is
kept but neither run nor reported until it is back in view.

Real time on any CPU (the daemon's scorer, `realtime=True`; offline analysis runs the
model on everything):

- a buffer whose audio is quieter than `asd.skip_below_dbfs` is not run through
  the model (no crops, MFCC or Light-ASD): nobody makes a sound, so every face
  gets `SILENT_LOGIT` and `heard=False`; faces are still detected and tracked;
- a tick predicted to cost more than `asd.budget_fraction` of the interval (a
  slow CPU, another process on a core) runs the model on as many faces as fit:
  the likeliest speakers first, and each other face once its last scores are
  old enough (`AGE_BONUS`), so every face is rescored in turn; a face not run
  keeps its last scores (`fresh=False`), and a new face not run yet (more new
  faces than fit) is `SILENT_LOGIT` until the next tick, where it comes first.
  The cost is predicted from the measured cost of past ticks;
- while other processes keep a core busy (`gazed.hardware.OtherLoad`), the
  model's threads do not spin (a spinning thread fights that process for its
  core and the tick gets slower, not faster).

Frames of the buffer before a track's first detection reuse its first box;
the newest frame's audio, when the buffer stops short of its 40 ms, is padded
by mirroring the last samples (zeros would read as silence on exactly the
frame the decision is about). `timings` holds the milliseconds of each stage
of the last call; with a `meter` (`gazed.sim.CostProfile.charge`: a simulated
run on another CPU's profile) they are what the profile says the call costs,
and the budget above plans with those, so a simulated run decides the same on
every machine.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Protocol

import numpy as np

from gazed import paper
from gazed.camera_geometry import view_factors, warp_box
from gazed.config import AsdConfig, Config, FacesConfig
from gazed.frames import Snapshot
from gazed.hardware import OtherLoad
from gazed.paths import models_dir as default_models_dir
from gazed.perception import crops as C
from gazed.perception.embedding_cache import EmbeddingCache
from gazed.perception.faces import FaceFinder
from gazed.perception.mfcc import mfcc, samples_for_frames
from gazed.perception.resample import grid, resample_audio
from gazed.perception.tracking import IouTracker, Track

log = logging.getLogger("gazed")

FPS = paper.ASD_VIDEO_FPS
RATE = paper.ASD_AUDIO_RATE
MFCC_PER_FRAME = paper.MFCC_PER_VIDEO_FRAME
HALF = paper.ASD_SMOOTH_FRAMES // 2
POSE_MEMORY_FRAMES = 200    # head poses kept for this many grid frames (8 s: longer than any track's gap)
SILENT_LOGIT = -10.0        # the score of every face of a buffer with no sound (far below any threshold)
AGE_BONUS = 1.5             # over budget: logits of priority a face gains per tick it was not run
COST_SMOOTHING = 0.3        # weight of the newest tick in the predicted cost
CONTENDED_CORES = (0.3, 0.6)   # other processes' cores: below the first, threads spin; above the second, not


class ModelLike(Protocol):
    """What the scorer needs of the ASD model beyond what `StreamingScorer` runs
    (`gazed.perception.asd_model.AsdModel`)."""

    contended: bool          # other processes hold a core: its threads must not spin
    cache: EmbeddingCache | None   # the visual encoder's stored results (`[asd] embedding_cache`), if any


@dataclass(frozen=True, slots=True)
class FaceScore:
    """A tracked face at the newest frame of a buffer."""

    track_id: int
    box: tuple[float, float, float, float]      # x1, y1, x2, y2, source pixels, newest frame
    score: float                                # speaking logit of the newest frame (> 0 = speaking)
    frame_scores: tuple[float, ...]             # per 25 fps frame of the buffer, oldest first
    frames: tuple[int, ...] = ()                # their indices on the 25 fps grid (k / 25 s)
    fresh: bool = True                          # False: not run this tick (over budget), last scores kept
    heard: bool = True                          # False: the buffer had no sound, the model was not run


def level_dbfs(samples: np.ndarray) -> float:
    """RMS level of int16 samples in dB full scale (-inf for digital silence)."""
    if len(samples) == 0:
        return float("-inf")
    rms = float(np.sqrt(np.mean(np.square(samples, dtype=np.float64))))
    return 20.0 * np.log10(rms / 32768.0) if rms > 0 else float("-inf")


@dataclass
class TickCost:
    """The measured cost of past ticks, smoothed: what the next one will cost."""

    fixed_ms: float | None = None               # everything but the model
    per_face_ms: float | None = None            # the model, per face run

    def add(self, fixed_ms: float, model_ms: float, faces_run: int) -> None:
        a = COST_SMOOTHING
        self.fixed_ms = fixed_ms if self.fixed_ms is None else (1 - a) * self.fixed_ms + a * fixed_ms
        if faces_run:
            per = model_ms / faces_run
            self.per_face_ms = per if self.per_face_ms is None else (1 - a) * self.per_face_ms + a * per

    def faces_within(self, budget_ms: float) -> int | None:
        """How many faces the model can run within `budget_ms` (at least 1); None: not known yet."""
        if self.fixed_ms is None or self.per_face_ms is None:
            return None
        return max(1, int((budget_ms - self.fixed_ms) // max(self.per_face_ms, 1e-3)))


def _centre_inside(box, width: int, height: int) -> bool:
    """Is the box's centre in the picture (the map of people's rule for "seen")?"""
    cx, cy = (box[0] + box[2]) / 2.0, (box[1] + box[3]) / 2.0
    return 0.0 <= cx < width and 0.0 <= cy < height


def buffer_audio(audio: np.ndarray, audio_t0: float, rate: int, k0: int, t_frames: int,
                 fps: float = FPS) -> np.ndarray:
    """The 16 kHz samples that give exactly 4 MFCC frames per grid frame k0 .. k0+T-1."""
    if rate != RATE:
        audio = resample_audio(audio, rate, RATE)
    need = samples_for_frames(MFCC_PER_FRAME * t_frames, RATE)
    i0 = int(round((k0 / fps - audio_t0) * RATE))
    seg = audio[max(0, i0): max(0, i0 + need)]
    if i0 < 0:
        seg = np.concatenate([np.zeros(min(-i0, need), np.int16), seg])
    if len(seg) < need:
        short = need - len(seg)
        tail = seg[::-1][:short] if len(seg) else np.zeros(0, np.int16)
        while len(tail) < short and len(seg):
            tail = np.concatenate([tail, seg[::-1]])[:short]
        seg = np.concatenate([seg, tail, np.zeros(short - len(tail), np.int16)])
    return np.ascontiguousarray(seg[:need], dtype=np.int16)


@dataclass
class _TrackCache:
    crops: dict[int, tuple[tuple[int, int, int, int], np.ndarray]] = field(default_factory=dict)


class SpeakerScorer:
    """Stateful real-time scorer of 1 s buffers (see the module doc)."""

    def __init__(self, models_dir: str | Path | None = None, asd: AsdConfig | None = None,
                 faces: FacesConfig | None = None, model=None, finder=None,
                 hfov_deg: float = paper.CAMERA_HFOV_DEG, realtime: bool = False,
                 meter: Callable[[dict[str, float]], dict[str, float]] | None = None) -> None:
        self.hfov_deg = float(hfov_deg)
        self.asd = asd or AsdConfig()
        self.faces = faces or FacesConfig()
        mdir = Path(models_dir) if models_dir is not None else default_models_dir()
        # (asd_model imports onnxruntime: loaded with the model, on the scoring thread)
        from gazed.perception.asd_model import AsdModel, StreamingScorer

        if model is None:
            built = AsdModel.from_config(self.asd, mdir)
            if realtime:
                log.info("ASD model: %s weights, %s visual encoder (%s), %d thread(s)", built.weights,
                         built.precision, built.precision_reason, self.asd.threads)
            model = built
        self.model: ModelLike = model
        self.stream = StreamingScorer(model)
        if finder is None:
            finder = FaceFinder.from_config(self.faces, mdir)
        self.finder = finder
        self.buffer_frames = max(1, int(round(self.asd.buffer_seconds * FPS)))
        # Detecting every n-th frame, "missing" must outlast one missed detection: a track
        # ends after max(max_missing_frames, 2 * detect_every) frames without its face.
        self.max_missing = max(self.faces.max_missing_frames, 2 * self.faces.detect_every)
        # the daemon's scorer keeps to its interval (module doc); offline analysis runs everything
        self.budget_ms = self.asd.interval_s * self.asd.budget_fraction * 1e3 if realtime else None
        self.skip_below_dbfs = self.asd.skip_below_dbfs if realtime else float("-inf")
        self.meter = meter        # measured timings -> charged ones (a cost profile), or None: as measured
        if realtime:              # (with a meter too: only how fast it runs depends on it, not the scores)
            self.others: OtherLoad | None = OtherLoad()
        else:
            self.others = None
        self.cost = TickCost()
        self.timings: dict[str, float] = {}
        self.reset()

    @classmethod
    def from_config(cls, config: Config, *, models_dir: str | Path | None = None, realtime: bool = True,
                    **kw) -> "SpeakerScorer":
        """The scorer the config describes: its model, face finder and camera (`realtime`: the
        daemon's, keeping to its interval; offline analysis passes False)."""
        mdir = models_dir if models_dir is not None else default_models_dir(config.paths.models_dir)
        return cls(mdir, config.asd, config.faces, hfov_deg=config.camera.hfov_deg, realtime=realtime, **kw)

    def reset(self) -> None:
        """Forget every track and cache (e.g. after the camera moved or the stream restarted)."""
        self.tracker = IouTracker(self.faces.iou_threshold, self.max_missing)
        self.stream.reset()
        self._cache: dict[int, _TrackCache] = {}
        self._last_k: int | None = None
        self._last_detected: int | None = None
        self._tick = 0
        self._last_run: dict[int, tuple[int, FaceScore]] = {}   # track id -> (tick, its last model scores)
        # head camera: grid frame -> (head pose, pixel -> world, world -> pixel), kept across ticks
        self._views: dict[int, tuple[tuple[float, float], np.ndarray, np.ndarray]] = {}

    def close(self) -> None:
        self.finder.close()

    # ------------------------------------------------------------------
    def _detect_frames(self, new_k: np.ndarray) -> list[int]:
        """Which new grid frames to detect: the newest, then every `detect_every` back."""
        if len(new_k) == 0:
            return []
        step = self.faces.detect_every
        stop = self._last_detected if self._last_detected is not None else int(new_k[0]) - 1
        out, k = [], int(new_k[-1])
        while k > stop and k >= new_k[0]:
            out.append(k)
            k -= step
        return sorted(out)

    def score(self, snapshot: Snapshot) -> list[FaceScore]:
        """Score the buffer; one `FaceScore` per live track, for its newest frame."""
        t_start = time.perf_counter()
        tm = {"detection": 0.0, "tracking": 0.0, "crops": 0.0, "mfcc": 0.0, "model": 0.0}
        frames = snapshot.frames
        if not frames:
            self._finish(tm, t_start, 0, [], float("-inf"), faces_run=0, detected=0)
            return []
        ks, src = grid([f.t for f in frames])
        if len(ks) == 0:
            self._finish(tm, t_start, 0, [], float("-inf"), faces_run=0, detected=0)
            return []
        ks, src = ks[-self.buffer_frames:], src[-self.buffer_frames:]
        by_k = {int(k): frames[int(j)].image for k, j in zip(ks, src)}
        warp = None
        if len(snapshot.poses) == len(frames):
            h, w = frames[-1].image.shape[:2]
            self._store_views(ks, src, snapshot.poses, w, h)
            warp = self._warp
        if self._last_k is not None and (ks[-1] < self._last_k or ks[0] > self._last_k + self.buffer_frames
                                         + self.max_missing):
            self.reset()  # time went backwards, or a long gap: start over
        new_k = ks if self._last_k is None else ks[ks > self._last_k]
        # 2-3. detect the chosen new frames and track
        detected = 0
        for k in self._detect_frames(new_k):
            detected += 1
            t0 = time.perf_counter()
            priors = list(self.tracker.boxes_at(k, warp).values())
            dets = self.finder.find(by_k[k], priors)
            t1 = time.perf_counter()
            self.tracker.update(k, dets, warp)
            tm["detection"] += (t1 - t0) * 1e3
            tm["tracking"] += (time.perf_counter() - t1) * 1e3
            self._last_detected = k
        n_new = len(new_k)
        self._last_k = int(ks[-1])
        newest = int(ks[-1])
        t0 = time.perf_counter()
        live = [t for t in self.tracker.active if newest - t.last <= self.max_missing]
        if warp is not None:
            # a head camera: a track carried off the picture by the head's turn is not a face of this
            # picture (it lives on and comes back if the head turns back, but is neither run nor reported)
            h, w = frames[-1].image.shape[:2]
            live = [t for t in live if _centre_inside(t.box_or_first(newest, self.max_missing, warp), w, h)]
        self.tracker.prune(int(ks[0]) - paper.ASD_SMOOTH_FRAMES)
        for k in [k for k in self._views if k < newest - POSE_MEMORY_FRAMES]:
            del self._views[k]
        tm["tracking"] += (time.perf_counter() - t0) * 1e3
        T = len(ks)
        t0 = time.perf_counter()
        samples = buffer_audio(snapshot.audio, snapshot.audio_t0, snapshot.rate, int(ks[0]), T)
        level = level_dbfs(samples)
        tm["mfcc"] = (time.perf_counter() - t0) * 1e3
        self._tick += 1
        live_ids = {tr.id for tr in live}
        self._last_run = {i: v for i, v in self._last_run.items() if i in live_ids}
        frames_now = tuple(int(k) for k in ks)
        if not live or level < self.skip_below_dbfs:
            # nobody in view, or nobody makes a sound: no crops, no MFCC, no model
            self._cache = {i: c for i, c in self._cache.items() if i in live_ids}
            if not live:
                self.stream.reset()
            out = [FaceScore(tr.id, tuple(float(v) for v in tr.box_or_first(newest, self.max_missing, warp)),
                             SILENT_LOGIT, (SILENT_LOGIT,) * T, frames_now, heard=False) for tr in live]
            self._finish(tm, t_start, n_new, out, level, faces_run=0, detected=detected)
            return out
        run = self._faces_to_run(live)
        # 4. crops
        t0 = time.perf_counter()
        crops: dict[int, np.ndarray] = {}
        boxes_now: dict[int, tuple] = {}
        for tr in live:
            if tr.id in run:
                crops[tr.id], boxes_now[tr.id] = self._track_crops(tr, ks, by_k, warp)
            else:
                boxes_now[tr.id] = tr.box_or_first(newest, self.max_missing, warp)
        self._cache = {i: c for i, c in self._cache.items() if i in boxes_now}
        tm["crops"] = (time.perf_counter() - t0) * 1e3
        # 5. MFCC
        t0 = time.perf_counter()
        feats = mfcc(samples, RATE)[: MFCC_PER_FRAME * T]
        tm["mfcc"] += (time.perf_counter() - t0) * 1e3
        # 6. model (its threads spin only while no other process holds a core)
        load = self.others.cores() if self.others is not None else None
        if load is not None:
            lo, hi = CONTENDED_CORES
            self.model.contended = load > hi or (self.model.contended and load > lo)
        t0 = time.perf_counter()
        scores = self.stream.score_tick(feats, crops, n_new)
        tm["model"] = (time.perf_counter() - t0) * 1e3
        out = []
        for tr in live:
            box = tuple(float(v) for v in boxes_now[tr.id])
            if tr.id in scores:
                s = np.asarray(scores[tr.id], dtype=np.float64)
                face = FaceScore(tr.id, box, float(s[-1]), tuple(float(v) for v in s), frames_now[T - len(s):])
                self._last_run[tr.id] = (self._tick, face)
            elif tr.id in self._last_run:
                last = self._last_run[tr.id][1]
                face = FaceScore(tr.id, box, last.score, last.frame_scores, last.frames, fresh=False)
            else:                              # new, and over the budget: not scored yet (next tick, first)
                face = FaceScore(tr.id, box, SILENT_LOGIT, (SILENT_LOGIT,) * T, frames_now, fresh=False)
            out.append(face)
        self._finish(tm, t_start, n_new, out, level, faces_run=len(crops), detected=detected)
        if load is not None:
            self.timings["other_cores"] = round(load, 2)
            self.timings["spinning"] = float(not self.model.contended)
        return out

    def _faces_to_run(self, live: list[Track]) -> set[int]:
        """The tracks the model runs on this tick: all of them within the budget, else as many
        as fit, by priority = last decision score + AGE_BONUS per tick since it was last run
        (a track never run comes first)."""
        ids = {tr.id for tr in live}
        k = None if self.budget_ms is None else self.cost.faces_within(self.budget_ms)
        if k is None or k >= len(live):
            return ids

        def priority(tr: Track) -> float:
            if tr.id not in self._last_run:
                return float("inf")
            tick, face = self._last_run[tr.id]
            recent = face.frame_scores[-max(1, self.buffer_frames // 2):]
            return float(np.mean(recent)) + AGE_BONUS * (self._tick - tick)

        # never-run tracks come first, but within the budget too: on a CPU far behind, running every
        # new face at once makes the tick dearer still, the gap to the next one grows past a track's
        # life and every face is new again (a spiral); the rest wait for the next tick, unscored
        ranked = sorted(live, key=priority, reverse=True)
        return {tr.id for tr in ranked[:k]}

    def _finish(self, tm: dict[str, float], t_start: float, n_new: int, out: list[FaceScore],
                level: float, faces_run: int, detected: int) -> None:
        total = (time.perf_counter() - t_start) * 1e3
        timings = {**tm, "total": total, "new_frames": n_new, "detected_frames": detected, "faces": len(out),
                   "faces_run": faces_run, "audio_dbfs": round(level, 1) if np.isfinite(level) else -200.0}
        if self.meter is not None:
            timings = self.meter(timings)
        if self.model.cache is not None:       # counts, not costs: after the meter, so no profile charges them
            timings["embedding_cache_hits"] = self.model.cache.hits
            timings["embedding_cache_misses"] = self.model.cache.misses
        if faces_run:
            self.cost.add(timings["total"] - timings["model"], timings["model"], faces_run)
        self.timings = timings

    def _store_views(self, ks: np.ndarray, src: np.ndarray, poses, width: int, height: int) -> None:
        """Each grid frame's head pose and view factors, computed once per frame and pose."""
        for k, j in zip(ks, src):
            pose = poses[int(j)]
            known = self._views.get(int(k))
            if known is None or known[0] != pose:
                self._views[int(k)] = (pose, *view_factors(pose, width, height, self.hfov_deg))

    def _warp(self, box, a: int, b: int):
        """A box seen at grid frame a, where it is seen at frame b (the head turned between)."""
        va, vb = self._views.get(a), self._views.get(b)
        if va is None or vb is None or (abs(va[0][0] - vb[0][0]) < 1e-3 and abs(va[0][1] - vb[0][1]) < 1e-3):
            return box
        return warp_box(box, vb[2] @ va[1])

    def _track_crops(self, tr: Track, ks: np.ndarray, by_k: dict[int, np.ndarray], warp=None):
        """(T, 112, 112) crops of track `tr` over grid frames `ks`, and its box at the newest."""
        hold = self.max_missing
        first = tr.first
        k_lo = max(first, int(ks[0]) - HALF)
        hist = np.arange(k_lo, int(ks[-1]) + 1)
        boxes = np.array([tr.box_or_first(int(k), hold, warp) for k in hist], dtype=np.float64)
        # Zero-padded at the window's start: that is the track's real start (as offline), or
        # HALF frames before the buffer, so every buffer frame's window is whole there.
        params = C.smooth_causal(boxes)
        cache = self._cache.setdefault(tr.id, _TrackCache())
        out = np.empty((len(ks), C.CROP, C.CROP), np.uint8)
        first_p = params[0]
        for i, k in enumerate(ks):
            k = int(k)
            p = params[k - k_lo] if k >= k_lo else first_p
            # The crop depends on the smoothed box only through its integer rectangle.
            key = C.crop_rect(*p)
            hit = cache.crops.get(k)
            if hit is not None and hit[0] == key:
                out[i] = hit[1]
            else:
                crop = C.crop_face(by_k[k], *p)
                cache.crops[k] = (key, crop)
                out[i] = crop
        for k in [k for k in cache.crops if k < int(ks[0])]:
            del cache.crops[k]
        return out, boxes[-1]
