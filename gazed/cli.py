"""The `gazed` command line.

Each command lives in `gazed/commands/<name>.py` with two functions:
`configure(parser)` adds its arguments (and must stay cheap: heavy imports go
inside `main`), and `main(args, config) -> int` runs it. User mistakes are
raised as `GazedError` and printed here as one line with exit status 2. A
command listed in `COMMANDS` whose module is missing is an error (a broken
install), never a command silently left out.

SIGTERM and SIGINT from the first line of `entry` on (docs/daemon.md,
"Stopping it while it starts"): `entry` installs its handlers before anything
else and only then unblocks the two signals (a parent may start gazed with
them blocked; one sent meanwhile arrives at that point). While the command
line is parsed a signal is only remembered. Then, for the daemon, one stops
the start-up (`StoppedWhileStarting`: one line, exit status 0, no record file
left behind) until the daemon's event loop handles the signals itself, and
once the daemon has stopped further ones are ignored. Any other command gets
the signals back as it found them, so it behaves as any command: SIGINT is
"gazed: interrupted" and exit status 130, SIGTERM the system's default (a
signal remembered during the parsing is delivered then).
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import logging
import os
import re
import signal
import sys
from collections.abc import Iterator, Sequence
from typing import Any

from gazed import __version__
from gazed.errors import GazedError

# (words, module, help). Without a command, `gazed` runs the daemon.
COMMANDS: list[tuple[tuple[str, ...], str, str]] = [
    (("train", "motion"), "train_motion", "train the head-motion VAE and fixation MLP"),
    (("eval", "motion"), "eval_motion", "reproduce the paper's motion-model analysis"),
    (("eval", "naturalness"), "eval_naturalness", "compare VAE and baseline head motion with human data"),
    (("motion", "generate"), "motion_generate", "generate a head trajectory to a target"),
    (("bench", "motion"), "bench_motion", "time trajectory generation"),
    (("export", "asd"), "export_asd", "export Light-ASD to ONNX"),
    (("asd",), "asd", "run active-speaker detection on a video file"),
    (("bench", "asd"), "bench_asd", "time one real-time scoring tick"),
    (("bench", "daemon"), "bench_daemon", "measure the daemon's real-time numbers on a replayed 3-face scene"),
    (("bench", "web"), "bench_web", "measure the operator console: CPU with one page, capture-to-display latency"),
    (("health",), "health", "ask the running daemon how it is"),
    (("fake-robot",), "fake_robot", "serve a simulated Nao head over qi"),
    (("bench", "world"), "bench_world", "time the simulated room: head-camera frames and microphones"),
    (("bench", "robot"), "bench_robot", "time the qi path: setAngles streaming vs angleInterpolation, reconnection"),
    (("robot", "check"), "robot_check", "the pre-flight check before a session: robot, head, Autonomous Life, "
                                      "camera, microphone, CPU, scorer; changes nothing"),
    (("robot", "look"), "robot_look", "turn the robot's head to (yaw, pitch) degrees"),
    (("robot", "latency"), "robot_latency", "measure the head camera's latency from a known head move"),
    (("report",), "report", "plot a --record file"),
    (("sim",), "sim", "run the daemon on a simulated clock over a room or a file (as fast as it computes)"),
    (("dataset", "import"), "dataset_import", "import head motion from a GoPro recording"),
    (("dataset", "show"), "dataset_show", "plot and check a head-motion dataset"),
]


STARTUP_SIGNALS = (signal.SIGTERM, signal.SIGINT)


class StoppedWhileStarting(BaseException):
    """SIGTERM or SIGINT while the daemon starts: leave cleanly, exit status 0.

    A BaseException, as KeyboardInterrupt is: an `except Exception` on the way
    up (in a library being imported, say) must not swallow it."""

    def __init__(self, signum: int) -> None:
        self.signum = signum
        super().__init__(signal.Signals(signum).name)


# The start-up handling of SIGTERM and SIGINT (see the module docstring).
_previous: dict[int, Any] | None = None   # the handlers ours replaced; None: ours are not installed
_mode = "defer"                            # "defer" or "ignore": remember; "stop": raise StoppedWhileStarting
_received: int | None = None               # the first signal that came


def _on_signal(signum: int, frame: Any) -> None:
    global _received
    if _received is not None:
        return                             # already acted on (or to be): one is enough
    _received = signum
    if _mode == "stop":
        raise StoppedWhileStarting(signum)


def _install() -> bool:
    """Put our handler on SIGTERM and SIGINT (if not yet), then unblock them; True if installed now."""
    global _previous, _received, _mode
    installed = _previous is None
    if installed:
        _received, _mode = None, "defer"
        _previous = {sig: signal.signal(sig, _on_signal) for sig in STARTUP_SIGNALS}
    if hasattr(signal, "pthread_sigmask"):
        signal.pthread_sigmask(signal.SIG_UNBLOCK, STARTUP_SIGNALS)   # a pending one is handled here
    return installed


def hold_signals() -> None:
    """`entry`, first thing: remember a SIGTERM or SIGINT until the command is known."""
    _install()


def release_signals() -> None:
    """A command other than the daemon: the signals' handlers as they were before `entry`,
    and a signal that came during the parsing delivered to them now."""
    if _previous is None:
        return
    _restore()
    if _received is not None:
        signal.raise_signal(_received)     # SIGINT: KeyboardInterrupt; SIGTERM: the default action


def stop_on_signal() -> bool:
    """The daemon is starting: from here until its event loop handles SIGTERM and SIGINT,
    either one raises `StoppedWhileStarting` (one that came already does so now). Installs
    the handlers when `entry` has not (`main` called in-process); True if it did."""
    global _mode
    installed = _install()
    _mode = "stop"
    if _received is not None:
        raise StoppedWhileStarting(_received)
    return installed


def stop_if_signalled() -> None:
    """A check point of the daemon's start-up: raise `StoppedWhileStarting` if a signal
    came (and something on the way swallowed the exception it raised)."""
    if _previous is not None and _mode == "stop" and _received is not None:
        raise StoppedWhileStarting(_received)


@contextlib.contextmanager
def signals_deferred() -> Iterator[None]:
    """A step that must not be cut in two (opening the record file): a signal during it
    is acted on right after it. A no-op unless the daemon is starting."""
    global _mode
    if _previous is None or _mode != "stop":
        yield
        return
    _mode = "defer"
    try:
        yield
    finally:
        _mode = "stop"
    if _received is not None:
        raise StoppedWhileStarting(_received)


def daemon_stopped(installed: bool) -> None:
    """The daemon's loop is over (its handlers gone with it): the handlers `stop_on_signal`
    installed are put back as they were, or (under `entry`) further signals are ignored,
    the exit status being the run's."""
    global _mode
    if _previous is None:
        return
    if installed:
        _restore()
        return
    _mode = "ignore"
    for sig in STARTUP_SIGNALS:
        signal.signal(sig, _on_signal)      # back from the loop's (which put the defaults back)


def _restore() -> None:
    global _previous
    previous, _previous = _previous or {}, None
    for sig, handler in previous.items():
        signal.signal(sig, signal.SIG_DFL if handler is None else handler)


class _Parser(argparse.ArgumentParser):
    """argparse that takes every negative number as a value, `--yaw -1e3` too
    (argparse alone only knows -1 and -1.5 and calls -1e3 an unknown option)."""

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self._negative_number_matcher = re.compile(r"^-(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?$|^-(inf|nan)$")


def _common() -> argparse.ArgumentParser:
    p = _Parser(add_help=False)
    p.add_argument("--config", metavar="PATH", default=argparse.SUPPRESS,
                   help="config file (default: $GAZED_CONFIG, else built-in defaults)")
    p.add_argument("-v", "--verbose", action="store_true", default=argparse.SUPPRESS,
                   help="debug logging")
    return p


def build_parser() -> argparse.ArgumentParser:
    common = _common()
    parser = _Parser(
        prog="gazed", parents=[common],
        description="Look at whoever speaks. Without a command: run the daemon.")
    parser.add_argument("--version", action="version", version=f"gazed {__version__}")
    run = importlib.import_module("gazed.commands.run")
    run.configure(parser)
    parser.set_defaults(_module=run)

    subs = parser.add_subparsers(title="commands", metavar="COMMAND")
    groups: dict[str, argparse._SubParsersAction] = {}
    for words, module_name, help_ in COMMANDS:
        try:
            module = importlib.import_module(f"gazed.commands.{module_name}")
        except ModuleNotFoundError as err:
            if err.name != f"gazed.commands.{module_name}":
                raise
            raise RuntimeError(f"`gazed {' '.join(words)}`: its module gazed.commands.{module_name} "
                               "is missing (a broken install?)") from err
        action = subs
        for i, word in enumerate(words[:-1]):
            key = " ".join(words[: i + 1])
            if key not in groups:
                g = action.add_parser(word, help=f"{word} commands", parents=[common])
                groups[key] = g.add_subparsers(title=f"{word} commands", metavar="COMMAND", required=True)
            action = groups[key]
        sub = action.add_parser(words[-1], help=help_, description=help_, parents=[common])
        module.configure(sub)
        sub.set_defaults(_module=module)
    return parser


def _setup_logging(verbose: bool) -> None:
    logging.basicConfig(
        level=logging.DEBUG if verbose else logging.INFO,
        format="%(asctime)s %(levelname).1s %(name)s: %(message)s",
        datefmt="%H:%M:%S",
        stream=sys.stderr,
    )


def main(argv: Sequence[str] | None = None) -> int:
    try:
        args = build_parser().parse_args(argv)
        _setup_logging(getattr(args, "verbose", False))
        if args._module.__name__ != "gazed.commands.run":
            release_signals()              # the daemon's own `main` says when it is starting
        from gazed.config import load_config

        config = load_config(getattr(args, "config", None))
        return int(args._module.main(args, config) or 0)
    except StoppedWhileStarting as stop:
        print(f"gazed: stopped while starting ({stop})", file=sys.stderr)
        return 0
    except GazedError as err:
        print(f"gazed: error: {err}", file=sys.stderr)
        return err.exit_code
    except KeyboardInterrupt:
        print("gazed: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        return 0


def entry() -> None:
    """Console-script entry point (and `python -m gazed`): `main`, then leave the process.

    SIGTERM and SIGINT are held first, before any further import (module docstring).
    LibQi's static destructors sometimes crash at interpreter exit (SIGSEGV or
    "terminate called without an active exception") once its threads have
    talked to a robot, which would turn a clean run into a failed one. Once
    `main` has returned everything is closed and flushed, so when qi was
    loaded the process leaves without running them.
    """
    hold_signals()
    rc = main()
    if "qi" in sys.modules:
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(rc)
    sys.exit(rc)


if __name__ == "__main__":
    entry()
