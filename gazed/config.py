"""Configuration: `config.toml` read into pydantic models.

Every section forbids unknown keys, so a typo is an error and not a silently
ignored setting. `load_config` turns validation errors into one line per bad
key, with its dotted path and the reason, raised as `ConfigError`.
"""

from __future__ import annotations

import os
import re
import tomllib
from pathlib import Path
from typing import Annotated, Literal

from pydantic import BaseModel, ConfigDict, Field, PositiveInt, ValidationError, field_validator, model_validator

from gazed import paper
from gazed.errors import ConfigError, read_text
from gazed.naoqi_api import MAX_FPS, NAO_CAMERA_HFOV_DEG, NAO_MICS, RESOLUTIONS
from gazed.web.address import parse_listen

ENV_CONFIG = "GAZED_CONFIG"
#: `[motion] variability`: the scale chosen on training folds (docs/motion.md, "Variability")
VARIABILITY_DEFAULT = 1.0
#: `[train] lambda_kl`: below the paper's, for the same reason (docs/motion.md)
LAMBDA_KL_DEFAULT = 3e-4

Beta = Annotated[float, Field(ge=0, lt=1)]
#: a qi endpoint: tcp://host:port, tcps:// for NAOqi 2.9's TLS port, [v6] hosts allowed
QI_URL = re.compile(r"^tcps?://([A-Za-z0-9._-]+|\[[0-9A-Fa-f:.]+\]):[0-9]{1,5}$")
#: a network camera OpenCV's FFmpeg backend reads, and a V4L2 device node
STREAM_URL = re.compile(r"^(rtsps?|rtmps?|https?|tcp|udp|srt)://\S+$")
V4L2_PATH = re.compile(r"^/dev/\S+$")


class Section(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, validate_default=True, allow_inf_nan=False)


class PathsConfig(Section):
    """Where the run-time models live (relative paths are taken from the repo root)."""

    models_dir: str = "models"


class MotionConfig(Section):
    """Head-motion generation (paper: "Head trajectory modelling")."""

    controller: Literal["vae", "baseline"] = "vae"
    model: str = "motion"                               # folder under models_dir
    fps: float = Field(paper.MOTION_FPS, gt=0)
    alpha_yaw: float = Field(paper.ALPHA_YAW, gt=0)
    alpha_pitch: float = Field(paper.ALPHA_PITCH, gt=0)
    endpoint_correction: bool = True                    # land exactly on the target
    baseline_speed_fraction: float = Field(0.1, gt=0, le=1)
    # A move ends once the trajectory stays within this of its end point (the
    # generated 2 s hold a creep of tenths of a degree; see Trajectory.settled).
    settle_tol_deg: float = Field(0.25, ge=0)
    # Human variety: each move is a new draw, its latent moved by this scale times one of the
    # training movements' own style residuals (gazed.motion.generator, "Variability"); 0 = the
    # paper's generator, the same movement to every target. Chosen on training folds only.
    variability: float = Field(VARIABILITY_DEFAULT, ge=0, le=4)
    # the draws' seeds come from this (None: a new one each run; `gazed sim` makes it 0)
    seed: int | None = None


class TrainConfig(Section):
    """Training hyper-parameters of the VAE and the fixation MLP (paper appendix)."""

    seed: int = 0
    latent_dim: int = Field(paper.LATENT_DIM, ge=1)
    vae_hidden: list[PositiveInt] = Field(default_factory=lambda: list(paper.VAE_HIDDEN), min_length=1)
    mlp_hidden: list[PositiveInt] = Field(default_factory=lambda: list(paper.MLP_HIDDEN), min_length=1)
    lambda_pos: float = Field(paper.LAMBDA_POS, ge=0)
    # Not the paper's 5e-3 (paper.LAMBDA_KL): at 3e-4 fewer latent dimensions collapse, the
    # decoder blurs the movements less and the style residuals a draw adds carry their spread;
    # judged on held-out folds (docs/motion.md, "Judged on movements it never saw").
    lambda_kl: float = Field(LAMBDA_KL_DEFAULT, ge=0)
    vae_epochs: int = Field(paper.VAE_EPOCHS, ge=1)
    vae_batch: int = Field(paper.VAE_BATCH, ge=1)
    vae_lr: float = Field(paper.VAE_LR, gt=0)
    mlp_epochs: int = Field(paper.MLP_EPOCHS, ge=1)
    mlp_lr: float = Field(paper.MLP_LR, gt=0)
    betas: tuple[Beta, Beta] = paper.ADAM_BETAS         # Adam's, each in [0, 1)
    min_frames: int = Field(5, ge=1)                    # shorter recordings are not movements
    # Not in the paper (see gazed/motion/train.py): the fixation MLP's loss also
    # penalises the decoded trajectory's end-point error (deg^2), on the training
    # targets and on random targets in the normalised box [-1, 1]^2. 0 = the paper.
    mlp_endpoint_weight: float = Field(0.1, ge=0)
    mlp_endpoint_samples: int = Field(256, ge=0)        # random targets per epoch for that term


class AsdConfig(Section):
    """Active-speaker detection (Light-ASD) and its real-time schedule."""

    # "ava": TalkSet fine-tuning calls moving lips "speaking" whatever the audio
    # (91-100 % of silent talking-face frames, docs/perception.md); AVA does not.
    weights: Literal["ava", "talkset"] = "ava"
    buffer_seconds: float = Field(paper.BUFFER_SECONDS, gt=0)
    interval_s: float = Field(paper.SCORE_INTERVAL_S, gt=0)
    threads: int = Field(2, ge=1)                      # onnxruntime intra-op threads
    # the visual encoder's precision: "int8" (7-bit weights: the same integers on every CPU),
    # "fp32" (exact), or "auto": int8 where the CPU has int8 dot products that beat fp32
    # (VNNI, AMX, AVX-512), fp32 on AVX2-only CPUs (see gazed.perception.asd_model.auto_precision)
    precision: Literal["auto", "int8", "fp32"] = "auto"
    # A buffer whose audio is quieter than this (RMS, dBFS) is not run through the model:
    # nobody makes a sound, so every face is scored silent (SpeakerScorer); -200: digital
    # silence only.
    skip_below_dbfs: float = Field(-55.0, ge=-200, le=0)
    # Over budget (a slow CPU, or another process on a core), a tick runs the model on the
    # faces that matter (the likeliest speakers) and on the others in turn, so scoring keeps
    # its interval; a face not run keeps its last scores. Fraction of interval_s per tick.
    budget_fraction: float = Field(0.8, gt=0, le=1)
    # A folder that keeps the visual encoder's results by their input ("": none), so runs over the
    # same pictures (a static camera's scene under another policy or seed, a sweep, `gazed asd` of
    # a clip scored before) run it once; exact (gazed.perception.embedding_cache). Not for live runs.
    embedding_cache: str = ""

    @field_validator("embedding_cache")
    @classmethod
    def _cache_folder(cls, v: str) -> str:
        path = Path(v).expanduser()
        if v and path.exists() and not path.is_dir():
            raise ValueError(f"a folder for the visual encoder's results, and {v!r} is a file")
        return v


class FacesConfig(Section):
    """Face detection (MediaPipe) and tracking."""

    model: Literal["full_range", "short_range"] = "full_range"   # the scan for new faces
    min_confidence: float = Field(0.5, ge=0, le=1)
    iou_threshold: float = Field(paper.ASD_TRACK_IOU, gt=0, lt=1)
    max_missing_frames: int = Field(paper.ASD_MAX_MISSING_FRAMES, ge=0)
    tiles: tuple[int, int] = (2, 2)                     # scan grid (cols, rows) besides the whole frame
    roi_scale: float = Field(3.0, ge=0)                 # re-find a tracked face in a square this many
                                                        # times its size; 0 = scan every pass instead
    roi_model: Literal["full_range", "short_range"] = "short_range"
    detect_every: int = Field(13, ge=1)                 # live: at most this many 25 fps frames between
                                                        # detected frames (13 = once per 0.5 s tick)
    min_track_frames: int = Field(paper.ASD_MIN_TRACK_FRAMES, ge=0)  # offline: shorter tracks dropped


class CameraConfig(Section):
    """The camera: device, size, and where it is mounted."""

    # "opencv": a camera on this machine (`device`: its index, a V4L2 path "/dev/video0", or a
    # network stream "rtsp://..." / "http://...", docs/devices.md); "naoqi": the robot's own camera
    # over the robot's qi session ([robot] backend = "qi"; `device` is the camera: 0 top, 1 bottom;
    # width x height a NAOqi resolution; `hfov_deg` defaults to the Nao's, docs/robot.md)
    backend: Literal["opencv", "naoqi"] = "opencv"
    device: int | str = 0
    timeout_s: float = Field(5.0, gt=0, le=60)          # a network stream's open and read time limit
    width: int = Field(640, gt=0)
    height: int = Field(480, gt=0)
    fps: float = Field(30.0, gt=0)
    hfov_deg: float = Field(paper.CAMERA_HFOV_DEG, gt=0, lt=180)
    # the field of view when `hfov_deg` is not given: "webcam" the paper's camera, "nao_top" the
    # Nao's top camera (60.9 deg, docs/robot.md); "auto": "nao_top" for backend = "naoqi"
    preset: Literal["auto", "webcam", "nao_top"] = "auto"
    # "head": the camera turns with the head (the paper's robot); "static": a fixed
    # camera; "auto": "head" for a live camera, "static" for a replayed file.
    mount: Literal["head", "static", "auto"] = "auto"
    # a replayed file only: see it through the simulated head (each frame re-projected for
    # the head's measured pose; the file = the world from the start pose). "auto" -> "head".
    virtual_head: bool = False
    # how much older a frame is than its read time (exposure to read; measure it for your
    # camera): a head-mounted camera's frame is matched to the head pose of that instant
    latency_s: float = Field(0.0, ge=0, le=1)

    @model_validator(mode="before")
    @classmethod
    def _nao_field_of_view(cls, data):
        """Without `hfov_deg`, the preset's field of view: a naoqi camera (preset "auto") and
        preset "nao_top" see what the Nao's top camera sees, "webcam" what the paper's did."""
        if isinstance(data, dict) and "hfov_deg" not in data:
            preset = data.get("preset", "auto")
            if preset == "nao_top" or (preset == "auto" and data.get("backend") == "naoqi"):
                data = {**data, "hfov_deg": NAO_CAMERA_HFOV_DEG}
        return data

    @field_validator("device")
    @classmethod
    def _camera_device(cls, v: int | str) -> int | str:
        if isinstance(v, int):
            if v < 0:
                raise ValueError(f"a camera index is 0 or more (got {v})")
            return v
        if not (STREAM_URL.match(v) or V4L2_PATH.match(v)):
            raise ValueError(f"expected a camera index (0, 1, ...), a V4L2 device (/dev/video0) or a stream URL "
                             f"(rtsp://, http://, ...), got {v!r}")
        return v

    @model_validator(mode="after")
    def _nao_formats(self):
        if self.backend == "naoqi" and not isinstance(self.device, int):
            raise ValueError(f"a naoqi camera is device 0 (top) or 1 (bottom) (got {self.device!r})")
        if self.backend == "naoqi":
            if (self.width, self.height) not in RESOLUTIONS.values():
                sizes = ", ".join(f"{w}x{h}" for w, h in RESOLUTIONS.values())
                raise ValueError(f"a naoqi camera is {sizes} (got {self.width}x{self.height})")
            if not 1 <= self.fps <= MAX_FPS:
                raise ValueError(f"a naoqi camera runs at 1..{MAX_FPS} fps (got {self.fps:g})")
            if self.device > 1:
                raise ValueError(f"a naoqi camera is device 0 (top) or 1 (bottom) (got {self.device})")
        return self


class AudioConfig(Section):
    """The microphone."""

    # "sounddevice": a microphone on this machine (`device`); "naoqi": the robot's four microphones
    # over the robot's qi session ([robot] backend = "qi"), 48 kHz decimated to `rate`
    backend: Literal["sounddevice", "naoqi"] = "sounddevice"
    device: int | str | None = None                     # sounddevice id or name; None = default
    # the input's channels: 1 = mono; more (a microphone array, e.g. 4) go to the voice's
    # direction ([hearing] mics in the same order), their mean to everything else
    channels: int = Field(1, ge=1, le=32)
    rate: int = Field(paper.ASD_AUDIO_RATE, gt=0)
    block_ms: float = Field(20.0, gt=0)

    @model_validator(mode="after")
    def _nao_rate(self):
        if self.backend == "naoqi" and 48000 % self.rate:
            raise ValueError(f"the naoqi microphones' 48000 Hz is decimated: rate must divide it (got {self.rate})")
        return self


class AttentionConfig(Section):
    """Choosing where to look (paper: softmax(beta * scores) over the faces; docs/attention.md)."""

    # "group": a belief over who speaks for everyone known (faces and their scores, people out of view,
    # the voice's direction, voice activity, turn-taking) and the head pose of most expected time on the
    # speaker (gazed.attention.belief, .action); "paper": softmax(beta * scores) over the faces of each
    # scored snapshot, nothing else
    policy: Literal["group", "paper"] = "group"
    beta: float = Field(paper.SOFTMAX_BETA, ge=0)
    # Below this decision score every face counts as silent. Light-ASD's 1 s-window logits
    # are low with the AVA weights (a speaker's 0.5 s mean mostly -1..+1, a listener's lower,
    # silent audio lower still; README, "Known limits").
    silence_threshold: float = -1.0
    on_silence: Literal["sample", "hold"] = "sample"    # "sample" is the paper's behaviour
    seed: int | None = None
    min_move_deg: float = Field(1.0, ge=0)             # stay when the head is on the face (its box, >= this)
    # a face's score = mean logit of its newest frames over this span; 0 = the newest frame
    # alone (the paper's rule). 0.5 s = the part of the 1 s buffer that is new each tick.
    score_window_s: float = Field(0.5, ge=0, le=paper.BUFFER_SECONDS)
    # -- policy "group" (gazed.attention.policy; the paper's policy ignores these) --
    stick: float = Field(1.5, ge=0)                     # hysteresis: the current target's bonus (x 0.1 s)
    asd_weight: float = Field(2.0, ge=0)                # how much a face's score moves the belief (x this / 2)
    voice_weight: float = Field(4.0, ge=0)              # how much the voice's direction does (x this / 4)
    voice_sigma_deg: float = Field(8.0, gt=0)           # how near the voice's direction a person must be
    idle_after_s: float = Field(1.5, ge=0)              # silence this long: look around, as a person would
    glance_s: float = Field(2.5, gt=0)                  # ... a glance's median length (log-normal)
    search_after_s: float = Field(0.6, ge=0)            # a voice no face in view has, scored this long:
                                                        # look for its speaker among the people out of view
    explore_deg: float = Field(100.0, ge=0, le=119.5)   # how far to either side to look for people
    turn_s: float = Field(2.0, gt=0)                    # while someone speaks: the floor changes this often (mean)
    horizon_s: float = Field(3.0, gt=0)                 # ... a pose is worth its expected time on the speaker
                                                        # over this long (gazed.attention.action)
    # -- the map of people (gazed.attention.people), whatever the policy --
    join_deg: float = Field(12.0, gt=0)                 # a new face track within this of someone: them again
    memory_half_life_s: float = Field(300.0, gt=0)      # a person out of view fades this slowly ...
    gone_after_s: float = Field(1.5, gt=0)              # ... one in view but not seen for this long has left

    @property
    def score_frames(self) -> int:
        """`score_window_s` on the model's 25 fps grid (at least the newest frame)."""
        return max(1, round(self.score_window_s * paper.ASD_VIDEO_FPS))


class HearingConfig(Section):
    """Voice activity and the voice's direction (gazed.hearing; docs/attention.md)."""

    # "webrtc": the WebRTC detector on the mono input (8/16/32/48 kHz); "off": the policy takes
    # "someone speaks" from the faces' scores
    vad: Literal["webrtc", "off"] = "webrtc"
    vad_mode: int = Field(2, ge=0, le=3)                # 0 = least ... 3 = most aggressive against noise
    onset_s: float = Field(0.06, gt=0, le=1)            # this much voiced in a row: speech begins
    hangover_s: float = Field(0.3, gt=0, le=3)          # this much unvoiced: speech has ended
    # the direction of arrival: "array" from the input's microphone channels (`mics`), "auto" the
    # same when the input gives channels (the world, the Nao's microphones) and none otherwise (a
    # mono microphone), "off" none
    # "naoqi": the robot's ALSoundLocalization events over qi ([robot] backend = "qi")
    doa: Literal["auto", "array", "naoqi", "off"] = "auto"
    sensitivity: float = Field(0.9, ge=0, le=1)         # doa = "naoqi": ALSoundLocalization's Sensitivity
    # the array, head frame, metres (x fwd, y left, z up): "nao" the Nao's four; "stereo" a pair across the head
    # `spacing_m` apart, left channel first (a stereo USB microphone or webcam: [audio] channels = 2); or a list
    mics: Literal["nao", "stereo"] | list[tuple[float, float, float]] = "nao"
    spacing_m: float = Field(0.1, gt=0.005, le=1)       # mics = "stereo": the two capsules' distance
    algorithm: Literal["NormMUSIC", "MUSIC", "SRP"] = "NormMUSIC"     # pyroomacoustics.doa
    # "head": the array turns with the head (the Nao's microphones, the world's); "static": it stands
    # still, its x axis where the robot faces at yaw 0 (a USB array on the table, [audio] channels)
    array_mount: Literal["head", "static"] = "head"
    window_s: float = Field(0.25, gt=0, le=2)           # the audio of one estimate ...
    every_s: float = Field(0.1, gt=0, le=2)             # ... made this often, while there is sound
    freq_range: tuple[float, float] = (300.0, 3500.0)   # Hz
    nfft: int = Field(256, ge=64, le=4096)              # STFT length at 16 kHz (scaled with the rate)
    grid_deg: float = Field(2.0, gt=0, le=30)           # candidate azimuths this far apart
    min_confidence: float = Field(0.2, ge=0, le=1)      # estimates below this are not used
    stall_s: float = Field(2.0, gt=0)                   # no channels this long while sound arrives: degraded

    @field_validator("mics")
    @classmethod
    def _two_mics(cls, v):
        if isinstance(v, list) and len(v) < 2:
            raise ValueError("a direction of arrival needs two microphones or more")
        return v

    @property
    def mic_count(self) -> int:
        """How many channels the array expects (gazed.hearing.hearing.array_positions has the positions)."""
        return {"nao": len(NAO_MICS), "stereo": 2}[self.mics] if isinstance(self.mics, str) else len(self.mics)

    @model_validator(mode="after")
    def _band(self):
        lo, hi = self.freq_range
        if not 0 < lo < hi:
            raise ValueError(f"freq_range must be two frequencies, low < high (got {list(self.freq_range)})")
        return self


class RobotConfig(Section):
    """The robot: a simulated head or a Nao over qi."""

    backend: Literal["fake", "qi"] = "fake"
    # NAOqi's address: tcp://host:port (tcps:// for NAOqi 2.9's TLS port)
    url: str = "tcp://nao.local:9559"
    stiffness: float = Field(1.0, ge=0, le=1)
    stiffness_on_exit: float = Field(1.0, ge=0, le=1)
    servo_lag_s: float = Field(0.06, ge=0)              # fake head: first-order lag
    speed_limit_dps: float = Field(400.0, gt=0)         # fake head: speed cap
    reconnect_max_s: float = Field(10.0, gt=0)
    call_timeout_s: float = Field(2.0, gt=0)            # a qi call slower than this = robot lost
    play: Literal["stream", "interpolation"] = "interpolation"  # trajectories: one timed interpolation, or streamed set-points
    stream_speed_fraction: float = Field(1.0, gt=0, le=1)  # setAngles speed fraction of streamed set-points
    # which robot: the head's joint limits and pitch-by-yaw table (gazed/robot/base.py)
    model: Literal["nao", "pepper"] = "nao"
    # "pause": on connect gazed pauses what moves the head on its own (BasicAwareness, background,
    # listening, speaking movements; never Autonomous Life's state) and gives it back on exit;
    # "leave": gazed changes nothing (docs/first-session.md)
    autonomous_life: Literal["pause", "leave"] = "pause"
    # what gazed paused, kept before it changes anything so a killed gazed's next start gives it
    # back; "auto": $STATE_DIRECTORY, else $XDG_STATE_HOME/gazed, else ~/.local/state/gazed
    state_file: str = "auto"

    @field_validator("url")
    @classmethod
    def _qi_url(cls, v: str) -> str:
        if not QI_URL.match(v):
            raise ValueError("expected tcp://HOST:PORT (or tcps://), e.g. tcp://nao.local:9559")
        return v


class HealthConfig(Section):
    """The local health socket."""

    # "auto": /run/gazed/health.sock when /run/gazed exists (systemd's RuntimeDirectory),
    # else $XDG_RUNTIME_DIR/gazed.sock, else /tmp/gazed-<uid>/health.sock. A path given
    # here is used as it is, and its directory must exist.
    socket: str = "auto"
    status_interval_s: float = Field(5.0, gt=0)         # the console's periodic status line


class WebConfig(Section):
    """The operator console in the browser (gazed.web; docs/console.md)."""

    # "[HOST:]PORT" to serve it (also `--web`); "" = off. HOST defaults to 127.0.0.1.
    listen: str = ""
    fps: float = Field(12.5, gt=0, le=30)              # camera frames sent to each page per second
    jpeg_quality: int = Field(70, ge=10, le=95)
    max_width: int = Field(640, ge=64)                  # frames wider than this are scaled down to it

    @field_validator("listen")
    @classmethod
    def _listen(cls, v: str) -> str:
        if v:
            parse_listen(v)
        return v


class Config(Section):
    paths: PathsConfig = PathsConfig()
    motion: MotionConfig = MotionConfig()
    train: TrainConfig = TrainConfig()
    asd: AsdConfig = AsdConfig()
    faces: FacesConfig = FacesConfig()
    camera: CameraConfig = CameraConfig()
    audio: AudioConfig = AudioConfig()
    attention: AttentionConfig = AttentionConfig()
    hearing: HearingConfig = HearingConfig()
    robot: RobotConfig = RobotConfig()
    health: HealthConfig = HealthConfig()
    web: WebConfig = WebConfig()

    @model_validator(mode="after")
    def _together(self):
        """The rules between sections, checked once, where the config is read."""
        if self.asd.interval_s > self.asd.buffer_seconds:
            raise ValueError(f"asd.interval_s = {self.asd.interval_s:g} is longer than asd.buffer_seconds = "
                             f"{self.asd.buffer_seconds:g}: frames between buffers would never be scored")
        if self.hearing.doa == "naoqi" and self.robot.backend != "qi":
            raise ValueError(NAOQI_DOA_NEEDS_QI)
        a, h = self.audio, self.hearing
        if (a.backend == "sounddevice" and a.channels > 1 and h.doa in ("auto", "array")
                and a.channels != h.mic_count):
            hint = ' (a stereo microphone: [hearing] mics = "stereo" and its spacing_m)' if a.channels == 2 else ""
            raise ValueError(f"[audio] channels = {a.channels} but [hearing] mics has {h.mic_count} "
                             f"microphones: they are the same channels{hint}")
        return self


NAOQI_DOA_NEEDS_QI = ('[hearing] doa = "naoqi" takes the robot\'s ALSoundLocalization: that needs '
                      '[robot] backend = "qi" (and no --dry-run or --world)')


def _describe(err: ValidationError) -> str:
    parts = []
    for e in err.errors():
        path = ".".join(str(p) for p in e["loc"]) or "(top level)"
        reason = "unknown key" if e["type"] == "extra_forbidden" else e["msg"].removeprefix("Value error, ")
        if e["type"] != "extra_forbidden" and "input" in e and not isinstance(e["input"], dict):
            reason += f" (got {e['input']!r})"
        parts.append(f"{path}: {reason}" if e["loc"] else reason)     # (a rule between sections)
    return "; ".join(parts)


REMOVED_KEYS = {
    ("asd", "workers"): "removed: the scorer is one stateful stage (face tracks carry over between "
                        "ticks); parallelism is onnxruntime's, asd.threads",
}


def parse_config(data: dict, source: str = "config") -> Config:
    """Validate a mapping (as read from TOML) into a `Config`."""
    gone = [f"{sec}.{key}: {why}" for (sec, key), why in REMOVED_KEYS.items()
            if isinstance(data.get(sec), dict) and key in data[sec]]
    if gone:
        raise ConfigError(f"{source}: {'; '.join(gone)}")
    try:
        return Config.model_validate(data)
    except ValidationError as err:
        raise ConfigError(f"{source}: {_describe(err)}") from None


def load_config(path: str | os.PathLike | None = None) -> Config:
    """Read the config from `path`, else `$GAZED_CONFIG`, else the built-in defaults."""
    if path is None:
        path = os.environ.get(ENV_CONFIG) or None
    if path is None:
        return Config()
    p = Path(path)
    text = read_text(p, missing="{path}: no such config file", unreadable="{path}: cannot read config ({err})",
                     error=ConfigError)
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise ConfigError(f"{p}: not valid TOML ({err})") from None
    return parse_config(data, str(p))
