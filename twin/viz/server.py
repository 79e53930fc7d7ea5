"""The meshcat server as a child process that this process owns, bound to 127.0.0.1 only.

meshcat 0.3.2's own spawning leaves the server running when its parent is killed (the child
has its own session and nothing watches the parent) and serves its web page on every
interface. `MeshcatServer` starts ``python -m twin.viz.server`` in its own process group,
reads the two URLs it prints, and ends the whole group on `stop` (context-manager exit,
interpreter exit, or SIGTERM of the parent); the server itself exits when its parent
disappears (it polls its parent's pid), so not even ``kill -9`` of the parent leaves its ports
held.

Run ``python -m twin.viz.server`` by hand for a server that outlives the shell's scripts.
"""
from __future__ import annotations

import atexit
import os
import signal
import subprocess
import sys
import tempfile
import threading
import time
import weakref

__all__ = ["MeshcatServer", "ServerError", "scene_commands", "shared_server"]

HOST = "127.0.0.1"
# run this file as __main__ without importing the twin package (pinocchio, scipy: seconds)
_BOOT = "import runpy, sys; sys.argv[0] = sys.argv.pop(1); runpy.run_path(sys.argv[0], run_name='__main__')"
_PARENT_POLL_S = 0.5
_running = weakref.WeakSet()


class ServerError(RuntimeError):
    """The meshcat server did not start; the message carries its output."""


class MeshcatServer:
    """A meshcat server subprocess (zmq + web), as a context manager.

    ``with MeshcatServer() as server: meshcat.Visualizer(zmq_url=server.zmq_url)``; the page
    is at ``server.web_url``. `stop` ends the server's process group and waits for it.

    Parameters
    ----------
    startup_timeout : float
        Seconds to wait for the server to print its URLs [s].
    """

    def __init__(self, *, startup_timeout: float = 30.0):
        self.startup_timeout = float(startup_timeout)
        self.process: subprocess.Popen | None = None
        self.zmq_url: str | None = None
        self.web_url: str | None = None
        self._log = None

    @property
    def pid(self) -> int | None:
        return None if self.process is None else self.process.pid

    @property
    def running(self) -> bool:
        return self.process is not None and self.process.poll() is None

    def start(self) -> "MeshcatServer":
        """Spawn the server (no-op if running) and wait for its URLs."""
        if self.running:
            return self
        self._log = tempfile.TemporaryFile()
        self.process = subprocess.Popen(
            [sys.executable, "-u", "-c", _BOOT, __file__, "--parent-pid", str(os.getpid())],
            stdin=subprocess.DEVNULL, stdout=self._log, stderr=subprocess.STDOUT,
            start_new_session=True)
        _running.add(self)
        _trap_sigterm()
        deadline = time.monotonic() + self.startup_timeout
        while True:
            urls = _urls(self._output())
            if urls is not None:
                self.zmq_url, self.web_url = urls
                return self
            if self.process.poll() is not None or time.monotonic() > deadline:
                output = self._output()
                self.stop()
                raise ServerError(f"meshcat server did not start within {self.startup_timeout:g} s "
                                  f"(exit code {self.process.returncode}); its output:\n{output}")
            time.sleep(0.05)

    def stop(self, timeout: float = 5.0) -> None:
        """End the server's process group (SIGTERM, then SIGKILL after ``timeout`` [s])."""
        process = self.process
        if process is not None and process.returncode is None:
            for sig in (signal.SIGTERM, signal.SIGKILL):
                try:
                    os.killpg(process.pid, sig)
                except ProcessLookupError:
                    pass
                try:
                    process.wait(timeout)
                    break
                except subprocess.TimeoutExpired:
                    continue
        _running.discard(self)
        _release_sigterm()
        if self._log is not None:
            self._log.close()
            self._log = None

    def __enter__(self) -> "MeshcatServer":
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()

    def __repr__(self) -> str:
        state = f"pid {self.pid}, {self.web_url}" if self.running else "stopped"
        return f"<MeshcatServer {state}>"

    def _output(self) -> str:
        # pread: the child writes at the file offset it shares with this process; a seek here
        # between its two lines put the second over the first (zmq_url lost, a start timed out)
        fd = self._log.fileno()
        return os.pread(fd, os.fstat(fd).st_size, 0).decode("utf-8", "replace")


_saved_sigterm = None  # the SIGTERM handler set aside while servers run


def _trap_sigterm():
    # SIGTERM's default action skips atexit and context managers: turn it into SystemExit
    # while a server runs, so the server's group is ended on the way out
    global _saved_sigterm
    if _saved_sigterm is None and threading.current_thread() is threading.main_thread() \
            and signal.getsignal(signal.SIGTERM) is signal.SIG_DFL:
        _saved_sigterm = signal.signal(signal.SIGTERM, _exit_on_sigterm)


def _release_sigterm():
    global _saved_sigterm
    if _saved_sigterm is not None and not _running \
            and threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGTERM, _saved_sigterm)
        _saved_sigterm = None


def _exit_on_sigterm(signum, frame):
    raise SystemExit(128 + signum)


def _urls(output: str):
    found = {}
    for line in output.splitlines():
        key, _, value = line.strip().partition("=")
        if key in ("zmq_url", "web_url") and value:
            found[key] = value
    return (found["zmq_url"], found["web_url"]) if len(found) == 2 else None


def scene_commands(tree) -> list[bytes]:
    """A meshcat scene tree's packed commands in replay order: each node's object, properties
    and transform, depth first, then the animations. (meshcat replays a node's animation with
    the node: the root's, first, before the objects its colour tracks bind to exist.)"""
    from meshcat.servers.tree import walk

    nodes = list(walk(tree))
    drawing = [b for node in nodes for b in (node.object, *node.properties, node.transform) if b]
    return drawing + [node.animation for node in nodes if node.animation]


_shared: MeshcatServer | None = None


def shared_server() -> MeshcatServer:
    """This process's one reusable server, started on first use, stopped at exit."""
    global _shared
    if _shared is None or not _shared.running:
        _shared = MeshcatServer().start()
    return _shared


@atexit.register
def _stop_all():
    for server in list(_running):
        server.stop()


# --- the child process ------------------------------------------------------------------------

def main(argv=None) -> None:
    """Serve meshcat on 127.0.0.1 until SIGTERM, or until the process ``--parent-pid`` is gone."""
    import argparse

    import tornado.ioloop
    import tornado.web
    from meshcat.servers import zmqserver

    parser = argparse.ArgumentParser(prog="python -m twin.viz.server", description=main.__doc__)
    parser.add_argument("--parent-pid", type=int, default=None,
                        help="exit when this process is gone (default: serve until killed)")
    args = parser.parse_args(argv)

    class LoopbackApplication(tornado.web.Application):
        def listen(self, port, address=HOST, **kwargs):
            return super().listen(port, address=address, **kwargs)

    class LoopbackBridge(zmqserver.ZMQWebSocketBridge):
        def make_app(self):
            return LoopbackApplication([
                (r"/static/(.*)", zmqserver.StaticFileHandlerNoCache,
                 {"path": zmqserver.VIEWER_ROOT, "default_filename": zmqserver.VIEWER_HTML}),
                (r"/", zmqserver.WebSocketHandler, {"bridge": self}),
            ])

        def send_scene(self, websocket):
            for command in scene_commands(self.tree):
                websocket.write_message(command, binary=True)

    bridge = LoopbackBridge(host=HOST)
    print(f"zmq_url={bridge.zmq_url}")
    print(f"web_url={bridge.web_url}")
    if args.parent_pid is not None:
        def watch_parent():
            if os.getppid() != args.parent_pid:
                bridge.ioloop.stop()
        tornado.ioloop.PeriodicCallback(watch_parent, _PARENT_POLL_S * 1000).start()
    bridge.run()  # SIGTERM's default action ends it; the kernel frees its ports


if __name__ == "__main__":
    main()
