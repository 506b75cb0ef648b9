"""Face detection: 30-90 px faces in 640x480 frames, from composites of the real clips
(made by the face-recall study, studies/face_recall.py, whose own tests are in test_studies.py)."""

import sys
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from gazed.errors import GazedError
from gazed.media import read_clip
from gazed.paths import REPO_ROOT
from gazed.perception.faces import (
    CONTAINMENT,
    CUT_MARGIN,
    NMS_IOU,
    Detection,
    FaceDetector,
    FaceFinder,
    containment,
    inner_edges,
    iou,
    nms,
    reaches,
    tile_grid,
)

if str(REPO_ROOT) not in sys.path:
    sys.path.insert(0, str(REPO_ROOT))
from studies.face_recall import make_test_set  # noqa: E402

DATA = Path(__file__).parent / "data"
MODELS = REPO_ROOT / "models"


@pytest.fixture(scope="module")
def clips():
    return [read_clip(DATA / "face1.mp4"), read_clip(DATA / "face4.mp4")]


@pytest.fixture(scope="module")
def test_set(clips):
    with FaceDetector(MODELS, "full_range") as full:
        return make_test_set(clips, full, sizes=(30, 45, 60, 90), images=3, seed=3)


def test_models_are_in_the_repo():
    for name in ("face_detection_full_range_sparse.tflite", "face_detection_short_range.tflite"):
        assert (MODELS / "face_detection" / name).stat().st_size > 100_000
    assert (MODELS / "face_detection" / "LICENSE").is_file()


def test_finder_discovers_new_faces_by_scanning_then_keeps_them(test_set):
    img, boxes, size = next(x for x in test_set if x[2] == 30)
    with FaceDetector(MODELS, "full_range", tiles=(2, 2)) as tiled:
        every_pass = tiled.detect(img)               # all 5 passes on one frame
    assert len(every_pass) >= 2
    finder = FaceFinder(MODELS, tiles=(2, 2), roi_scale=3.0)
    try:
        found: list = []
        for _ in range(5):                       # one scan pass per call: whole frame + 4 tiles
            found = finder.find(img, [d.box for d in found])
        assert all(any(iou(b.box, d.box) >= 0.5 for d in found) for b in every_pass)
        calls = finder.calls
        finder.find(img, [d.box for d in found])
        assert finder.calls - calls == len(found) + 1   # one region per face + one scan pass
    finally:
        finder.close()


def test_detector_boxes_are_in_source_pixels(clips):
    img = clips[1].frames[0].image
    with FaceDetector(MODELS, "full_range") as det:
        (d,) = det.detect(img)
        small = det.detect(img[::2, ::2].copy())
    x1, y1, x2, y2 = d.box
    assert 150 < x2 - x1 < 350 and 250 < (x1 + x2) / 2 < 450    # face4's face, 700x700 frame
    assert iou(np.array(small[0].box) * 2, d.box) > 0.8


def test_bad_model_settings():
    with pytest.raises(GazedError, match="unknown face model"):
        FaceDetector(MODELS, "huge_range")
    with pytest.raises(GazedError, match="missing"):
        FaceDetector(DATA, "full_range")


def test_tile_grid_covers_the_frame_with_overlap():
    tiles = tile_grid(640, 480, 2, 2, 0.25)
    assert len(tiles) == 4
    cover = np.zeros((480, 640), bool)
    for x1, y1, x2, y2 in tiles:
        cover[y1:y2, x1:x2] = True
    assert cover.all()
    assert tiles[0][2] > tiles[1][0]           # neighbours overlap
    assert tile_grid(640, 480, 1, 1) == []


def test_nms_keeps_the_best_of_overlapping_boxes():
    a = Detection((0, 0, 10, 10), 0.9)
    b = Detection((1, 1, 11, 11), 0.8)
    c = Detection((50, 50, 60, 60), 0.7)
    inner = Detection((2, 2, 8, 8), 0.95)
    assert nms([b, a, c]) == [a, c]
    assert nms([a, inner]) == [inner]


def test_finder_rescans_everything_when_a_tracked_face_is_lost(test_set):
    """A head-mounted camera turned: every face moved; the next detection finds them all."""
    img, boxes, size = next(x for x in test_set if x[2] == 60)
    with FaceDetector(MODELS, "full_range", tiles=(2, 2)) as tiled:
        every_pass = tiled.detect(img)
    finder = FaceFinder(MODELS, tiles=(2, 2), roi_scale=3.0)
    try:
        stale = [(b.box[0] + 200, b.box[1], b.box[2] + 200, b.box[3]) for b in every_pass]
        calls = finder.calls
        found = finder.find(img, stale)
        assert finder.calls - calls == len(stale) + 5          # regions, then all 5 passes
        assert all(any(iou(b.box, d.box) >= 0.5 for d in found) for b in every_pass)
    finally:
        finder.close()


# ---- one face, one box (issue 18) ---------------------------------------------------------------
ISSUE_FACE = (67, 171, 116, 221)       # the face of the person at +35 deg, at the picture's edge
ISSUE_PIECE = (80, 203, 103, 227)      # a box inside it, found as a face of its own: a second track


def test_containment_sees_a_small_box_inside_a_face_where_iou_does_not():
    assert iou(ISSUE_FACE, ISSUE_PIECE) < NMS_IOU                 # why IoU suppression kept both
    assert containment(ISSUE_FACE, ISSUE_PIECE) == pytest.approx(23 * 18 / (23 * 24))   # 0.75
    assert containment(ISSUE_PIECE, ISSUE_FACE) == containment(ISSUE_FACE, ISSUE_PIECE)
    assert containment((0, 0, 10, 10), (2, 2, 8, 8)) == 1.0           # wholly inside, however small
    assert containment((0, 0, 10, 10), (10, 0, 20, 10)) == 0.0        # touching
    assert containment((0, 0, 10, 10), (20, 20, 30, 30)) == 0.0
    assert containment((0, 0, 10, 10), (5, 5, 5, 5)) == 0.0           # empty
    assert 0.6 <= CONTAINMENT <= 0.7


def test_nms_keeps_one_box_for_a_face_with_a_box_inside_it():
    face, piece = Detection(ISSUE_FACE, 0.9), Detection(ISSUE_PIECE, 0.6)
    assert nms([piece, face]) == [face]
    assert nms([face, piece], threshold=NMS_IOU, contain=1.01) == [face, piece]   # IoU alone: both
    # two people side by side stay two, even with their boxes overlapping
    left, right = Detection((100, 100, 150, 150), 0.9), Detection((140, 100, 190, 150), 0.8)
    assert nms([right, left]) == [left, right]


def test_a_box_cut_by_a_tile_yields_to_the_face_found_whole():
    whole = Detection((52, 126, 145, 219), 0.8)              # the whole-frame pass's face
    under = Detection((81, 202, 117, 237), 0.56, cut=True)   # below the lower tiles' top edge (y 206)
    assert containment(whole.box, under.box) < CONTAINMENT  # no box measure tells it from a neighbour
    assert nms([under, whole]) == [whole]
    assert nms([Detection(under.box, 0.99, cut=True), whole]) == [whole]      # even more confident
    alone = Detection((300, 200, 330, 230), 0.7, cut=True)   # a face only a tile saw (cut) stays
    assert nms([alone, whole]) == [whole, alone]


def test_inner_edges_are_the_tile_edges_inside_the_picture():
    assert inner_edges((0, 206, 366, 480), 640, 480) == (False, True, True, False)
    assert inner_edges((274, 0, 640, 274), 640, 480) == (True, False, False, True)
    assert inner_edges((0, 0, 640, 480), 640, 480) == (False, False, False, False)
    edges, size = (False, True, True, False), (366, 274)
    assert reaches((10, 0, 40, 30), size, edges)                          # boxed up to the cut
    assert reaches((10, -8, 40, 30), size, edges)                         # across it
    assert reaches((10, 4, 40, 34), size, edges, CUT_MARGIN * 30)         # a few px from it
    assert reaches((340, 40, 366, 70), size, edges)                       # the right (inner) edge
    assert not reaches((10, 40, 40, 70), size, edges, CUT_MARGIN * 30)
    assert not reaches((0, 40, 30, 70), size, edges)                      # the picture's own edge


def _room_across_the_tiles(path: Path, clip: str, height: float, pitch: float) -> Path:
    """Three people, one at +35 deg in a 90 deg view whose face lies across the 2x2 tiles' border
    (y 206): the lower tile found the part under it as a face of its own (issue 18)."""
    clips = REPO_ROOT / "gazed" / "assets" / "demo_room"
    others = [c for c in "abcd" if c != clip][:2]
    text = "duration_s = 10.0\n[camera]\nhfov_deg = 90.0\n"
    for name, c, yaw, p in (("A", clip, 35.0, pitch), ("B", others[0], 5.0, 0.0), ("C", others[1], -25.0, 0.0)):
        text += (f'[[person]]\nname = "{name}"\nclip = "{clips / (c + ".mp4")}"\nyaw_deg = {yaw}\n'
                 f"pitch_deg = {p}\nface_height_deg = {height}\n")
    path.write_text(text + '[[turn]]\nperson = "B"\nstart_s = 0.0\nend_s = 10.0\n')
    return path


@pytest.mark.parametrize("clip, height, pitch", [("b", 12.0, -6.0), ("c", 20.0, -10.0)])
def test_one_face_per_person_in_world_frames_and_the_first_scored_snapshots(tmp_path, clip, height, pitch):
    """The rooms where the first scored snapshot had 4 faces for 3 people (a second track on the
    face at +35 deg): every pass of the finder, and the scorer's first ticks, give one each."""
    from gazed.config import Config
    from gazed.frames import Snapshot, VideoFrame
    from gazed.perception.scorer import SpeakerScorer
    from gazed.world.room import load_room
    from gazed.world.world import World

    world = World(load_room(_room_across_the_tiles(tmp_path / "room.toml", clip, height, pitch)))
    cam = world.camera
    people = [v.centre for v in world.in_view((0.0, 0.0))]
    assert len(people) == 3

    def one_each(boxes) -> bool:
        """As many boxes as people, each nearest to a different person."""
        nearest = {min(range(3), key=lambda i: np.hypot((b[0] + b[2]) / 2 - people[i][0],
                                                         (b[1] + b[3]) / 2 - people[i][1])) for b in boxes}
        return len(boxes) == 3 and len(nearest) == 3

    image = world.frame(0.0, (0.0, 0.0))
    with FaceDetector(MODELS, "full_range", tiles=(2, 2)) as tiled:
        assert one_each([d.box for d in tiled.detect(image)])
    # the daemon's scorer over 30 fps world frames, 1 s buffers every 0.5 s (silent: the ASD model
    # is not run, faces are still detected and tracked)
    cfg = Config()
    never_run = SimpleNamespace(contended=False, cache=None)     # what ModelLike declares; silent: not called
    scorer = SpeakerScorer(MODELS, cfg.asd, cfg.faces, model=never_run, realtime=True, hfov_deg=cam.hfov_deg)
    try:
        first = scorer.finder.find(image)
        assert one_each([d.box for d in first]), first
        assert one_each([d.box for d in scorer.finder.find(image, [d.box for d in first])])
        scorer.reset()
        ids: set[int] = set()
        for tick in range(3):
            last = int(round((1.0 + 0.5 * tick) * cam.fps))
            frames = tuple(VideoFrame(i / cam.fps, world.frame(i / cam.fps, (0.0, 0.0)), i)
                           for i in range(last - int(cam.fps) + 1, last + 1))
            snap = Snapshot(frames, np.zeros(16000, np.int16), frames[0].t, 16000, ((0.0, 0.0),) * len(frames))
            faces = scorer.score(snap)
            assert one_each([f.box for f in faces]), (tick, [(f.track_id, [round(v) for v in f.box]) for f in faces])
            ids |= {f.track_id for f in faces}
        assert len(ids) == 3, ids                                      # no second track on a face
    finally:
        scorer.close()


def test_what_other_threads_log_while_a_native_library_starts_is_not_lost():
    """TFLite (the detector) and PortAudio (`import sounddevice`, which mediapipe's import does)
    point fd 2 at /dev/null while they start: a line another thread logs meanwhile (the
    hand-over given back, the stop's summary) must still reach stderr."""
    import subprocess
    import sys

    prog = (
        "import logging, os, threading, time\n"
        "from gazed.native_output import held_logs\n"
        "logging.basicConfig(level=logging.INFO, format='%(message)s')\n"
        "inside = threading.Event()\n"
        "def native_start():\n"
        "    with held_logs():\n"
        "        keep = os.dup(2)\n"
        "        os.dup2(os.open(os.devnull, os.O_WRONLY), 2)\n"
        "        inside.set()\n"
        "        time.sleep(0.3)\n"
        "        os.dup2(keep, 2)\n"
        "t = threading.Thread(target=native_start)\n"
        "t.start()\n"
        "inside.wait()\n"
        "for i in range(5):\n"
        "    logging.info('line %d', i)\n"
        "t.join()\n"
        "logging.info('after')\n")
    out = subprocess.run([sys.executable, "-c", prog], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    assert out.stderr.splitlines() == ["line 0", "line 1", "line 2", "line 3", "line 4", "after"]
