"""A headless Chromium driven over the DevTools protocol on a pipe (standard library only).

Chromium (the system package) is started with ``--remote-debugging-pipe``: it reads
JSON commands from its file descriptor 3 and writes answers and events to 4, each
message ended by a NUL byte. :class:`Browser` opens one page, records what a person
would see go wrong (uncaught exceptions, ``console.error``, error log entries) and
every URL the page requests, runs JavaScript in it and takes screenshots.
"""

from __future__ import annotations

import base64
import fcntl
import io
import json
import os
import select
import shutil
import subprocess
import time
from typing import Any

import numpy as np

#: the name of Chromium's executable on Debian (``apt-get install chromium``) and others
DOMAINS = ("Runtime", "Log", "Page", "Network")
NAMES = ("chromium", "chromium-browser", "google-chrome", "google-chrome-stable")


def chromium() -> str | None:
    """The path of a Chromium on PATH, or None."""
    for name in NAMES:
        path = shutil.which(name)
        if path:
            return path
    return None


class Browser:
    """One headless Chromium with one page of ``width`` x ``height`` CSS pixels.

    WebGL runs on SwiftShader (a CPU renderer), so plotly's 3-D scenes draw without a
    GPU. Use as a context manager; ``errors`` and ``requests`` fill as events come.
    """

    def __init__(self, exe: str, width: int = 1200, height: int = 900,
                 timeout: float = 30.0) -> None:
        self.width, self.height, self.timeout = width, height, timeout
        self.errors: list[str] = []
        self.requests: list[str] = []
        self._events: list[dict[str, Any]] = []
        self._buf = b""
        self._id = 0
        to_r, self._to = os.pipe()
        self._from, from_w = os.pipe()
        # the child's ends above 4 (close-on-exec), so that putting one on 3 or 4 in the
        # child cannot overwrite the other
        high = [fcntl.fcntl(fd, fcntl.F_DUPFD_CLOEXEC, 10) for fd in (to_r, from_w)]
        os.close(to_r)
        os.close(from_w)

        def fds() -> None:  # the child's fd 3 reads our commands, its fd 4 answers
            os.dup2(high[0], 3)  # dup2 clears close-on-exec: 3 and 4 stay open
            os.dup2(high[1], 4)

        self._proc = subprocess.Popen(
            [exe, "--headless", "--no-sandbox", "--remote-debugging-pipe",
             "--use-angle=swiftshader", "--enable-unsafe-swiftshader", "--no-first-run",
             "--no-default-browser-check", "--disable-extensions", "--mute-audio",
             f"--window-size={width},{height}", "--hide-scrollbars", "about:blank"],
            stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
            preexec_fn=fds, close_fds=False,  # every other fd of ours is close-on-exec
        )
        for fd in high:
            os.close(fd)
        target = self.send("Target.createTarget", url="about:blank")["targetId"]
        self._session = self.send("Target.attachToTarget", targetId=target,
                                  flatten=True)["sessionId"]
        for domain in DOMAINS:
            self.send(f"{domain}.enable", session=True)
        self.send("Emulation.setDeviceMetricsOverride", session=True, width=width,
                  height=height, deviceScaleFactor=1, mobile=False)

    def __enter__(self) -> Browser:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        """End the browser (the one process this object started)."""
        if self._proc.poll() is None:
            self._proc.terminate()
            try:
                self._proc.wait(5)
            except subprocess.TimeoutExpired:
                self._proc.kill()
                self._proc.wait(5)
        for fd in (self._to, self._from):
            try:
                os.close(fd)
            except OSError:
                pass

    # ------------------------------------------------------------ protocol
    def _read(self, deadline: float) -> dict[str, Any]:
        while b"\0" not in self._buf:
            left = deadline - time.monotonic()
            ready, _, _ = select.select([self._from], [], [], max(0.0, left))
            if not ready:
                raise TimeoutError("Chromium did not answer in time")
            chunk = os.read(self._from, 1 << 20)
            if not chunk:
                raise RuntimeError("Chromium closed its DevTools pipe")
            self._buf += chunk
        raw, self._buf = self._buf.split(b"\0", 1)
        msg: dict[str, Any] = json.loads(raw)
        return msg

    def _note(self, msg: dict[str, Any]) -> None:
        """Record an event: errors, requests."""
        method, p = msg.get("method", ""), msg.get("params", {})
        if method == "Runtime.exceptionThrown":
            d = p["exceptionDetails"]
            self.errors.append(d.get("exception", {}).get("description") or d.get("text", ""))
        elif method == "Runtime.consoleAPICalled" and p.get("type") in ("error", "assert"):
            self.errors.append(" ".join(str(a.get("value", a.get("description", "")))
                                        for a in p.get("args", [])))
        elif method == "Log.entryAdded" and p["entry"].get("level") == "error":
            self.errors.append(f"{p['entry'].get('source')}: {p['entry'].get('text')}")
        elif method == "Network.requestWillBeSent":
            self.requests.append(p["request"]["url"])
        self._events.append(msg)

    def send(self, method: str, *, session: bool = False, **params: Any) -> dict[str, Any]:
        """Send one command and wait for its answer (events meanwhile are recorded)."""
        self._id += 1
        msg: dict[str, Any] = {"id": self._id, "method": method, "params": params}
        if session:
            msg["sessionId"] = self._session
        os.write(self._to, json.dumps(msg).encode() + b"\0")
        deadline = time.monotonic() + self.timeout
        while True:
            got = self._read(deadline)
            if got.get("id") == self._id:
                if "error" in got:
                    raise RuntimeError(f"{method}: {got['error']}")
                out: dict[str, Any] = got.get("result", {})
                return out
            self._note(got)

    def wait_event(self, method: str) -> dict[str, Any]:
        """Wait for the page's next event ``method`` (one already recorded counts)."""
        for i, ev in enumerate(self._events):
            if ev.get("method") == method:
                return self._events.pop(i)
        deadline = time.monotonic() + self.timeout
        while True:
            got = self._read(deadline)
            self._note(got)
            if got.get("method") == method:
                return self._events.pop()

    # ------------------------------------------------------------ the page
    def open(self, url: str) -> None:
        """Load ``url`` and wait for its load event and two animation frames."""
        self.send("Page.navigate", session=True, url=url)
        self.wait_event("Page.loadEventFired")
        self.evaluate("new Promise(r => requestAnimationFrame(() => requestAnimationFrame(r)))")

    def evaluate(self, expression: str) -> Any:
        """The value of a JavaScript expression (a promise is awaited); it must be
        JSON-able (end a promise of a DOM object with ``.then(() => true)``)."""
        out = self.send("Runtime.evaluate", session=True, expression=expression,
                        awaitPromise=True, returnByValue=True)
        if "exceptionDetails" in out:
            raise RuntimeError(f"{expression[:60]}: {out['exceptionDetails'].get('text')}")
        return out["result"].get("value")

    def screenshot(self) -> np.ndarray:
        """``(H, W, 3)`` uint8 RGB of the page as shown."""
        from PIL import Image

        data = self.send("Page.captureScreenshot", session=True, format="png")["data"]
        return np.asarray(Image.open(io.BytesIO(base64.b64decode(data))).convert("RGB"))
