"""The `--record FILE.jsonl` writer: one JSON object per line.

Lines are buffered by the file object and flushed at every status tick and on
exit, so a run that is stopped by a signal still leaves a complete file.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any, TextIO

from gazed.errors import GazedError
from gazed.paths import check_output_file


class Recorder:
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
