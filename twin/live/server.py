"""The live session's sources and run loop: a TCP listener (`TcpSource`), a followed file
(`FileSource`), and `run`, which feeds a `twin.live.LiveSession` until the session ends.

A source runs in its own thread: it stamps each packet's lines with their arrival time
(`time.perf_counter`, the start of their lag) and queues them; `run` takes them in order on the
caller's thread. When the estimator falls behind (a line waited longer than `LAG_BUDGET` and
more are queued) a line's sample is recorded but not estimated (decimated, counted in the
session's counts and said in session.json), so no backlog grows: one in a row while the wait is
under two budgets, so that the samples estimated stay spread over the stream (the model's input
between two of them, the measured force when it drives the model, is then the line between
samples two steps apart, not across a hole), every one beyond (the lag's bound first).

TCP: one client at a time or several, each connection's first line its header; when a
connection closes the listener keeps listening, and the next one's header is a reconnection.
A followed file is read as it grows (a partial last line waits for its end); a file that shrinks
or is replaced is read again from its start, as a new connection.

The session ends (`END_REASONS`, `EXIT_CODES`): a sample at or past the record's end processed
("record_end", exit 0), no line for ``idle_timeout`` seconds after the first ("idle_timeout",
exit 5; the wait for the first line is not bounded), a stop request, e.g. SIGINT or SIGTERM
("signal", exit 6).
"""
from __future__ import annotations

import os
import queue
import selectors
import socket
import threading
import time

from .protocol import LineDecoder, SkippedLine

__all__ = ["EXIT_CODES", "LAG_BUDGET", "FileSource", "TcpSource", "parse_address", "run"]

# the exit code of `twin live` for each way a session ends
EXIT_CODES = {"record_end": 0, "idle_timeout": 5, "signal": 6}
# a line that waited this long [s] with more queued behind it may be recorded, not estimated; past
# twice this long it is: 0.2 s of the 0.25 s a lag's 99th percentile may reach, the rest for the
# estimate itself and a slow update
LAG_BUDGET = 0.1
_POLL = 0.05  # [s] how often the loop looks at the stop request and the idle time
_FOLLOW_POLL = 0.02  # [s] between reads of a followed file at its end


def parse_address(text: str, option: str = "address") -> tuple:
    """``HOST:PORT`` as (host, port); a ValueError naming ``option`` and the text otherwise."""
    host, sep, port = str(text).rpartition(":")
    try:
        number = int(port)
    except ValueError:
        number = -1
    if not sep or not host or not 0 <= number < 65536:
        raise ValueError(f"{option} {text!r}: expected HOST:PORT (e.g. 127.0.0.1:5555; port 0 = a free one)")
    host = host.strip("[]")
    try:  # before anything is written: an address no socket can take
        socket.getaddrinfo(host, number, type=socket.SOCK_STREAM)
    except (socket.gaierror, UnicodeError) as err:
        raise ValueError(f"{option} {text!r}: no such host {host!r} ({err})") from None
    return host, number


class _Source(threading.Thread):
    """A thread that queues ``(connection, line number, text, arrival)`` for each line and
    ``(connection, None, None, arrival)`` when a connection ends."""

    def __init__(self, name):
        super().__init__(name=name, daemon=True)
        self.lines = queue.Queue()
        self.connections = 0
        self._stop_request = threading.Event()
        self.error = None

    def stop(self):
        self._stop_request.set()

    def _queue(self, connection, numbered, arrival):
        for number, text in numbered:
            self.lines.put((connection, number, text, arrival))


class TcpSource(_Source):
    """Listens on ``host``:``port`` (port 0: a free one; ``address`` says which) from the moment it
    is made; `start` reads the connections."""

    def __init__(self, host: str, port: int):
        super().__init__("twin-live-tcp")
        family = socket.AF_INET6 if ":" in host else socket.AF_INET
        self._server = socket.socket(family, socket.SOCK_STREAM)
        self._server.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            self._server.bind((host, port))
        except OSError as err:
            self._server.close()
            raise OSError(err.errno, f"--listen {host}:{port}: cannot listen there ({err.strerror})") from None
        self._server.listen(4)
        self._server.setblocking(False)
        self.address = self._server.getsockname()[:2]

    def run(self):
        selector = selectors.DefaultSelector()
        selector.register(self._server, selectors.EVENT_READ, None)
        try:
            while not self._stop_request.is_set():
                for key, _ in selector.select(timeout=_POLL):
                    if key.data is None:
                        connection, _ = self._server.accept()
                        connection.setblocking(False)
                        self.connections += 1
                        selector.register(connection, selectors.EVENT_READ, (self.connections, LineDecoder()))
                        continue
                    number, decoder = key.data
                    try:
                        data = key.fileobj.recv(65536)
                    except (ConnectionError, OSError):
                        data = b""
                    arrival = time.perf_counter()
                    if data:
                        self._queue(number, decoder.feed(data), arrival)
                        continue
                    self._queue(number, decoder.finish(), arrival)
                    self.lines.put((number, None, None, arrival))
                    selector.unregister(key.fileobj)
                    key.fileobj.close()
        except Exception as err:  # the loop sees it and ends the session
            self.error = err
        finally:
            for key in list(selector.get_map().values()):
                key.fileobj.close()
            selector.close()


class FileSource(_Source):
    """Follows the measurement CSV ``path`` (waiting for it to appear) as another program appends
    to it."""

    def __init__(self, path):
        super().__init__("twin-live-follow")
        self.path = os.fspath(path)
        if os.path.isdir(self.path):  # refused before any output is written; a missing file is waited for
            raise ValueError(f"{self.path}: a folder, not the measurement CSV to follow")

    def run(self):
        f = None
        try:
            while not self._stop_request.is_set():
                if f is None:
                    try:
                        f = open(self.path, "rb")
                    except FileNotFoundError:
                        time.sleep(_FOLLOW_POLL)
                        continue
                    self.connections += 1
                    decoder, identity = LineDecoder(), os.fstat(f.fileno()).st_ino
                data = f.read(65536)
                arrival = time.perf_counter()
                if data:
                    self._queue(self.connections, decoder.feed(data), arrival)
                    continue
                try:
                    now = os.stat(self.path)
                    replaced = now.st_ino != identity or now.st_size < f.tell()
                except FileNotFoundError:
                    replaced = False
                if replaced:  # a new file: its header again
                    f.close()
                    f = None
                    self.lines.put((self.connections, None, None, arrival))
                    continue
                time.sleep(_FOLLOW_POLL)
        except Exception as err:
            self.error = err
        finally:
            if f is not None:
                f.close()


def run(session, source: _Source, *, idle_timeout: float | None = None, stop: threading.Event | None = None,
        log=None) -> str:
    """Feed ``session`` the lines of ``source`` (started here, stopped on return) until it ends;
    returns the reason ("record_end", "idle_timeout", "signal"). ``stop``: set it to end the
    session (a signal handler does); ``log``: a function taking a line of text. Does not close the
    session (its caller does, with the reason)."""
    stop = stop or threading.Event()
    headers = set()
    last_line = None
    behind = False
    skipped = 0  # samples decimated in a row
    if not source.is_alive():
        source.start()
    try:
        while True:
            if stop.is_set():
                return "signal"
            if source.error is not None:
                raise source.error
            try:
                connection, number, text, arrival = source.lines.get(timeout=_POLL)
            except queue.Empty:
                if idle_timeout is not None and last_line is not None and \
                        time.perf_counter() - last_line >= idle_timeout:
                    return "idle_timeout"
                continue
            last_line = time.perf_counter()
            if number is None:
                if log is not None:
                    log(f"connection {connection} closed; listening")
                continue
            if connection not in headers:
                headers.add(connection)
                if log is not None and connection > 1:
                    log(f"connection {connection}: reconnected")
                try:
                    session.header(text, source=f"connection {connection}")
                except SkippedLine:
                    pass
                continue
            waited = last_line - arrival
            late = waited > LAG_BUDGET and not source.lines.empty()
            if late and not behind and log is not None:
                log("falling behind the stream: recording samples without estimating them (decimation)")
            if behind and source.lines.empty() and log is not None:
                log("caught up with the stream")
            behind = late or (behind and not source.lines.empty())
            skip = late and (skipped < 1 or waited > 2 * LAG_BUDGET)
            skipped = skipped + 1 if skip else 0
            session.feed_line(text, arrival=arrival, line=number, estimate=not skip)
            if session.ended is not None:
                return session.ended
    finally:
        source.stop()
