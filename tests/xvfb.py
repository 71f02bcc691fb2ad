"""A virtual X display for tests of windows: Xvfb, xdotool input, screenshots, a process's output lines.

Xvfb and xdotool come from Debian's packages (``xvfb``, ``xdotool``; ``./run test`` installs
them when missing). No window manager runs, so the keyboard goes to the window under the
pointer: :meth:`VirtualDisplay.key` moves the pointer into the window first.
"""

from __future__ import annotations

import os
import queue
import re
import select
import shutil
import subprocess
import threading
import time

import numpy as np

NEEDED = ("Xvfb", "xdotool")


def missing_tools() -> list[str]:
    return [t for t in NEEDED if shutil.which(t) is None]


class VirtualDisplay:
    """``with VirtualDisplay() as xd:`` an Xvfb server on a free display number (``xd.name``)."""

    def __init__(self, width: int = 1280, height: int = 800):
        self.width, self.height = width, height
        self.name = ""
        self._proc: subprocess.Popen | None = None

    def __enter__(self) -> VirtualDisplay:
        # -noreset: at a reset (the last client gone) Xvfb would write its number to -displayfd again;
        # the pipe stays open while the server runs (it writes the number and the newline separately)
        read, write = os.pipe()
        self._proc = subprocess.Popen(
            ["Xvfb", "-displayfd", str(write), "-screen", "0", f"{self.width}x{self.height}x24", "-nolisten", "tcp",
             "-noreset"], pass_fds=(write,), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        os.close(write)
        self._pipe = read
        text, end = b"", time.monotonic() + 30
        while not text.endswith(b"\n") and time.monotonic() < end:
            ready, _, _ = select.select([read], [], [], max(end - time.monotonic(), 0))
            chunk = os.read(read, 32) if ready else b""
            if not chunk:
                break
            text += chunk
        number = text.decode().strip()
        if not number.isdigit():
            self._proc.kill()
            raise RuntimeError(f"Xvfb did not report a display number within 30 s (got {text!r})")
        self.name = f":{number}"
        return self

    def __exit__(self, *exc) -> None:
        if self._proc is not None:
            self._proc.terminate()
            self._proc.wait(timeout=30)
            os.close(self._pipe)

    def env(self, **extra: str) -> dict[str, str]:
        """The environment of a program on this display (GLFW windows, MuJoCo's viewer)."""
        return {**os.environ, "DISPLAY": self.name, "MUJOCO_GL": "glfw", **extra}

    def xdotool(self, *args: str) -> None:
        subprocess.run(["xdotool", *args], env=self.env(), check=True, timeout=30)

    def key(self, *keys: str, at: tuple[int, int] = (300, 300)) -> None:
        """Type ``keys`` (xdotool names: ``space``, ``w``, ``ctrl+q``) into the window under ``at``."""
        self.xdotool("mousemove", str(at[0]), str(at[1]))
        for k in keys:
            self.xdotool("key", k)
            time.sleep(0.15)

    def double_click(self, x: int, y: int) -> None:
        self.xdotool("mousemove", str(x), str(y), "click", "--repeat", "2", "--delay", "40", "1")

    def screenshot(self) -> np.ndarray:
        """The whole screen, RGB ``(height, width, 3)`` uint8."""
        from PIL import ImageGrab

        return np.asarray(ImageGrab.grab(xdisplay=self.name).convert("RGB"))


class Lines:
    """A process's stdout lines, read on a thread, waited for by pattern."""

    def __init__(self, proc: subprocess.Popen):
        self.proc = proc
        self.seen: list[str] = []
        self._queue: queue.SimpleQueue[str | None] = queue.SimpleQueue()
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self) -> None:
        for line in self.proc.stdout:
            self._queue.put(line.rstrip("\n"))
        self._queue.put(None)

    def wait(self, pattern: str, timeout: float = 60.0) -> re.Match:
        """The first new line matching ``pattern`` (a regex), within ``timeout`` seconds."""
        end = time.monotonic() + timeout
        while True:
            left = end - time.monotonic()
            try:
                line = self._queue.get(timeout=max(left, 0.01))
            except queue.Empty:
                line = ""
            if line is None or left <= 0:
                raise AssertionError(f"no line matching {pattern!r} within {timeout} s; seen: {self.seen[-15:]}")
            if line:
                self.seen.append(line)
                match = re.search(pattern, line)
                if match:
                    return match
