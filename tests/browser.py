"""A headless Chromium for the tests' screenshots and DOM dumps (test_viz, test_dashboard; one per
session: conftest.py's ``chromium`` fixture)."""
import base64
import fcntl
import json
import os
import select
import shutil
import signal
import subprocess
import tempfile
import time
from pathlib import Path

import matplotlib.image
import numpy as np
import pytest

CHROMIUM = Path("/usr/bin/chromium")
needs_chromium = pytest.mark.skipif(not CHROMIUM.exists(),
                                    reason="/usr/bin/chromium is absent (apt-get install -y chromium)")
# The window: SwiftShader's cost grows with its pixels (measured per screenshot, CPU seconds of the
# browser's processes: 14 at 1200 x 800, 7 at 800 x 533, 6 at 600 x 400, 2 for an empty page). At
# 600 x 400 the 24 m block still spans ~565 px: the colour regions' thresholds are those set at
# 1200 x 800 times PX2, the lean's times PX (measured here: table 1620 px against 750, concrete
# 30300 against 15000, green at the peak 875 against 125 and 0 at rest, the lean 12.4 px against 7.5).
WIDTH, HEIGHT = 600, 400
PX = WIDTH / 1200  # lengths [px] against the 1200 x 800 view the checks were first measured in
PX2 = PX * PX  # areas [px^2] likewise
# what renders WebGL here: headless Chromium with SwiftShader (CPU) behind --enable-unsafe-swiftshader;
# --run-all-compositor-stages-before-draw keeps the compositor in step with the virtual time
CHROMIUM_FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
                  "--disable-component-update", "--no-first-run", "--disable-quic", "--disable-sync",
                  "--enable-unsafe-swiftshader", "--run-all-compositor-stages-before-draw",
                  f"--window-size={WIDTH},{HEIGHT}"]
# A page takes 1-3 s here (2 cores, loaded). Now and then Chromium 156's virtual time never runs
# out, whatever the page (idle, past any limit: 3 in 5 runs of one page without the flag above,
# still now and then with it under load): such an attempt is ended after 60 s and tried again.
SCREENSHOT_TIMEOUT = 60.0
SCREENSHOT_ATTEMPTS = 3


class Chromium:
    """One headless Chromium for the session's pages (the ``chromium`` fixture of conftest.py),
    driven over its DevTools pipe (``--remote-debugging-pipe``: JSON commands on fd 3, answers and
    events on fd 4, each ended by a NUL): each page is a navigation of its one tab, then what
    ``--virtual-time-budget`` with ``--screenshot`` or ``--dump-dom`` do from the command line,
    Emulation.setVirtualTimePolicy (pauseIfNetworkFetchesPending, the budget), at the budget's
    end Page.captureScreenshot or the document's outerHTML (measured: the exported page at rest is
    the same pixels either way). A browser start costs ~2 CPU s (SwiftShader's GPU process, the
    renderers), a page ~1-3; an attempt that hangs (virtual time that never runs out, above) ends
    this browser and runs in a new one."""

    def __init__(self):
        self.process = None

    def _start(self):
        self.profile = tempfile.mkdtemp(prefix="twin-chromium-")
        commands, self._commands = os.pipe()
        self._answers, answers = os.pipe()

        def on_fds_3_and_4():  # in the child, before exec (via fds above 4: a pipe's own may be 3 or 4)
            high = [fcntl.fcntl(fd, fcntl.F_DUPFD, 10) for fd in (commands, answers)]
            os.dup2(high[0], 3)
            os.dup2(high[1], 4)

        self.process = subprocess.Popen([str(CHROMIUM), *CHROMIUM_FLAGS, f"--user-data-dir={self.profile}",
                                         "--remote-debugging-pipe", "about:blank"],
                                        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                                        preexec_fn=on_fds_3_and_4, pass_fds=(3, 4), start_new_session=True)
        os.close(commands)
        os.close(answers)
        self._pending, self._next_id, self._events = b"", 0, []
        tab = next(t for t in self._call("Target.getTargets")["targetInfos"] if t["type"] == "page")
        self._session = self._call("Target.attachToTarget", {"targetId": tab["targetId"], "flatten": True})["sessionId"]
        self._call("Page.enable", session=True)
        # the command line's --window-size is the window; its page would be a little shorter
        self._call("Emulation.setDeviceMetricsOverride", {"width": WIDTH, "height": HEIGHT, "deviceScaleFactor": 1,
                                                          "mobile": False}, session=True)

    def _message(self, deadline):
        while b"\0" not in self._pending:
            left = deadline - time.monotonic()
            if left <= 0 or not select.select([self._answers], [], [], left)[0]:
                raise TimeoutError("chromium did not answer in time")
            chunk = os.read(self._answers, 1 << 20)
            if not chunk:
                raise EOFError(f"chromium exited ({self.process.poll()})")
            self._pending += chunk
        message, _, self._pending = self._pending.partition(b"\0")
        return json.loads(message)

    def _call(self, method, params=None, *, session=False, deadline=None):
        self._next_id += 1
        command = {"id": self._next_id, "method": method, "params": params or {}}
        if session:
            command["sessionId"] = self._session
        os.write(self._commands, json.dumps(command).encode() + b"\0")
        deadline = deadline or time.monotonic() + SCREENSHOT_TIMEOUT
        while True:
            message = self._message(deadline)
            if message.get("id") == self._next_id:
                assert "error" not in message, f"chromium: {method}: {message['error']}"
                return message["result"]
            self._events.append(message)

    def _event(self, method, deadline, where=lambda params: True):
        while True:
            for k, message in enumerate(self._events):
                if message.get("method") == method and message.get("sessionId") == self._session \
                        and where(message["params"]):
                    return self._events.pop(k)["params"]
            self._events.append(self._message(deadline))

    def _load(self, url, budget_ms, deadline):
        """Navigate to ``url`` and run it for ``budget_ms`` of virtual time."""
        self._events.clear()
        loader = self._call("Page.navigate", {"url": url}, session=True, deadline=deadline)["loaderId"]
        # the budget starts on the new document (set before the navigation, it would run out on the
        # old one: the file or server is another renderer)
        self._event("Page.frameNavigated", deadline, lambda p: p["frame"]["loaderId"] == loader
                    and "parentId" not in p["frame"])
        self._events.clear()
        self._call("Emulation.setVirtualTimePolicy", {"policy": "pauseIfNetworkFetchesPending", "budget": budget_ms},
                   session=True, deadline=deadline)
        self._event("Emulation.virtualTimeBudgetExpired", deadline)

    def _attempts(self, url, budget_ms, take):
        """``take(deadline)`` once ``url`` ran for ``budget_ms``, in a new browser after a hang."""
        for _ in range(SCREENSHOT_ATTEMPTS):
            try:
                if self.process is None:
                    self._start()
                deadline = time.monotonic() + SCREENSHOT_TIMEOUT
                self._load(url, budget_ms, deadline)
                taken = take(deadline)
                # a page left on the tab keeps SwiftShader's GPU process drawing its frames: a core
                # busy for the rest of the session (measured: 4 CPU min in a 4 min suite)
                self._call("Page.navigate", {"url": "about:blank"}, session=True, deadline=deadline)
                return taken
            except (TimeoutError, EOFError):
                self.close()
        pytest.fail(f"chromium hung {SCREENSHOT_ATTEMPTS} times on {url}")

    def screenshot(self, url: str, out: Path, *, budget_ms: int = 3000) -> np.ndarray:
        """RGB (HEIGHT x WIDTH x 3, 0..255) of ``url`` after ``budget_ms`` of virtual time (also
        written to ``out``)."""
        png = self._attempts(url, budget_ms, lambda deadline: self._call(
            "Page.captureScreenshot", {"format": "png"}, session=True, deadline=deadline)["data"])
        out.write_bytes(base64.b64decode(png))
        return np.round(255 * matplotlib.image.imread(out)[:, :, :3]).astype(int)

    def dump_dom(self, url: str, *, budget_ms: int) -> str:
        """The document of ``url`` (its outerHTML) after ``budget_ms`` of virtual time."""
        return self._attempts(url, budget_ms, lambda deadline: self._call(
            "Runtime.evaluate", {"expression": "document.documentElement.outerHTML", "returnByValue": True},
            session=True, deadline=deadline)["result"]["value"])

    def close(self):
        if self.process is None:
            return
        try:
            self._call("Browser.close", deadline=time.monotonic() + 10)
            self.process.wait(10)
        except (TimeoutError, EOFError, OSError, subprocess.TimeoutExpired):
            pass
        finally:
            if self.process.poll() is None:
                os.killpg(self.process.pid, signal.SIGKILL)  # the browser and its helper processes
                self.process.wait()
            os.close(self._commands)
            os.close(self._answers)
            shutil.rmtree(self.profile, ignore_errors=True)
            self.process = None
