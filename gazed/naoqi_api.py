"""Importing qi once, quietly (LibQi logs routine warnings to stderr: no
`qi.Application`, service registrations, which would clutter the console), and
NAOqi's documented numbers that the fake Nao and the qi capture sources share."""

from __future__ import annotations

import re
from types import ModuleType
from typing import Any, Protocol

from gazed.errors import DeviceError

_qi: ModuleType | None = None


def import_qi() -> ModuleType:
    """The `qi` module with LibQi's own logging cut down to errors."""
    global _qi
    if _qi is None:
        try:
            import qi
        except ImportError as err:  # pragma: no cover - qi is a dependency
            raise DeviceError(f"the qi package is not installed ({err}); pip install qi==3.1.5") from None
        qi.logging.setLevel(qi.logging.ERROR)
        _qi = qi
    return _qi


def first_line(err: BaseException) -> str:
    """The message of a qi error on one line: drop a remote traceback ("At:"),
    Boost's source locations ("[system:98 at ...]") and line breaks."""
    text = str(err).split("\nAt:")[0]
    text = re.sub(r"\s*\[system:\d+ at [^\]]*\]", "", text)
    text = " ".join(part.strip() for part in text.splitlines() if part.strip())
    return text or type(err).__name__



def start(obj: Any, method: str, *args: Any) -> Any:
    """`obj.method(*args)` over qi, not waited for: its qi future (`value(ms)`, `addCallback`),
    for a call that lasts (a timed interpolation) and is waited for elsewhere."""
    return getattr(obj, method)(*args, _async=True)


class QiHost(Protocol):
    """A head driven over qi, as the parts that use the robot's other services on the same
    connection see it (its camera and microphones, its sound localization): where it is, how
    long a call may take, and its qi session now (None while the robot is away; a new object
    after every reconnection)."""

    url: str
    call_timeout_s: float

    def session_now(self) -> Any | None: ...



class HostsQi(Protocol):
    """A robot as the capture sources see it (`gazed.robot.base.Robot`): its qi connection, if any."""

    @property
    def qi_host(self) -> QiHost | None: ...


def call(obj: Any, method: str, *args: Any, timeout_ms: int) -> Any:
    """`obj.method(*args)` over qi, waiting at most `timeout_ms` (qi's call idiom: an
    asynchronous call and its future's `value(ms)`, so a dead network cannot block forever).
    Raises qi's `RuntimeError` on failure or timeout, as the call itself would."""
    return start(obj, method, *args).value(timeout_ms)


def service(session: Any, name: str, *, timeout_ms: int) -> Any:
    """The proxy of service `name` on `session`, waiting at most `timeout_ms` (`RuntimeError`
    if the robot has no such service or does not answer)."""
    return call(session, "service", name, timeout_ms=timeout_ms)

# ---- NAOqi's numbers, as documented (sources in docs/robot.md, "The Nao's camera and microphones")

# ALVideoDevice: camera indexes, resolutions (index -> width, height), colour spaces (index -> layers)
TOP_CAMERA, BOTTOM_CAMERA = 0, 1
RESOLUTIONS: dict[int, tuple[int, int]] = {
    8: (40, 30),        # kQQQQVGA
    7: (80, 60),        # kQQQVGA
    0: (160, 120),      # kQQVGA
    1: (320, 240),      # kQVGA
    2: (640, 480),      # kVGA
    3: (1280, 960),     # k4VGA
}
K_VGA = 2
COLORSPACES: dict[int, tuple[str, int]] = {
    0: ("kYuvColorSpace", 1),       # the Y (luma) plane only
    9: ("kYUV422ColorSpace", 2),    # Y0 U Y1 V per pixel pair
    10: ("kYUVColorSpace", 3),
    11: ("kRGBColorSpace", 3),
    13: ("kBGRColorSpace", 3),      # OpenCV's order: what the daemon asks for
}
K_BGR = 13
K_YUV422 = 9                        # the cameras' own output (docs: "YUV422 color space")
MAX_FPS = 30
# getImageRemote's array: [0] width, [1] height, [2] layers, [3] colour space, [4] time stamp (s),
# [5] time stamp (us), [6] the pixels, [7] camera index, [8..11] left, top, right, bottom angle (rad)
IMAGE_FIELDS = ("width", "height", "layers", "colorspace", "seconds", "microseconds", "data", "camera",
                "left", "top", "right", "bottom")
# NAO V4/V5's cameras (MT9M114): 72.6 deg diagonal, 60.9 deg horizontal, 47.6 deg vertical field of view
NAO_CAMERA_HFOV_DEG = 60.9
NAO_CAMERA_VFOV_DEG = 47.6

# The Nao V5/V6 head microphones, metres, robot frame (x forward, y left, z up), relative to the
# head joint (Aldebaran's "Microphone" hardware page; docs/world.md asks for a second look).
NAO_MICS: tuple[tuple[float, float, float], ...] = (
    (0.0313, 0.0343, 0.2066),    # front left
    (0.0313, -0.0343, 0.2066),   # front right
    (-0.0267, 0.0343, 0.2066),   # rear left
    (-0.0267, -0.0343, 0.2066),  # rear right
)
NAO_MIC_NAMES = ("front-left", "front-right", "rear-left", "rear-right")

# ALAudioDevice: setClientPreferences' channel flags; the formats it delivers (all four channels at
# 48 kHz, or one at 16 kHz; 170 ms buffers: 8192 samples a channel at 48 kHz)
ALLCHANNELS, LEFTCHANNEL, RIGHTCHANNEL, FRONTCHANNEL, REARCHANNEL = 0, 1, 2, 3, 4
ALL_CHANNELS_RATE = 48000
ONE_CHANNEL_RATE = 16000
BUFFER_SAMPLES_48K = 8192
# The order of the four channels in a buffer, NAO V5/V6 heads (ros-naoqi/naoqi_driver's channel map
# for heads with a "Micro/Version"): rear left, rear right, front left, front right.
CHANNEL_ORDER = ("rear-left", "rear-right", "front-left", "front-right")
