"""The meshcat server in a subprocess, its web server bound to 127.0.0.1 only."""

from __future__ import annotations

import collections
import contextlib
import os
import queue
import subprocess
import sys
import threading
import time
import warnings
from pathlib import Path

from ..exceptions import MotionoptError

__all__ = ["MeshcatServer", "import_meshcat"]

# The meshcat server, with its web server bound to 127.0.0.1 (meshcat 0.3.2 binds
# its ZeroMQ socket to 127.0.0.1 but lets tornado listen on every interface). It
# exits when the process that started it goes away.
_SERVER_CODE = r"""
import os, sys, threading, time
import tornado.web

_listen = tornado.web.Application.listen


def _listen_loopback(self, port, address=None, **kwargs):
    return _listen(self, port, address="127.0.0.1", **kwargs)


tornado.web.Application.listen = _listen_loopback
_parent = os.getppid()


def _watch_parent():
    while True:
        time.sleep(1.0)
        if os.getppid() != _parent:
            os._exit(0)


threading.Thread(target=_watch_parent, daemon=True).start()
sys.argv = sys.argv[:1]
from meshcat.servers.zmqserver import main

main()
"""


def import_meshcat():
    with warnings.catch_warnings():  # meshcat 0.3.2 imports the deprecated zmq.eventloop.ioloop
        warnings.simplefilter("ignore", DeprecationWarning)
        import meshcat
        import meshcat.animation
    return meshcat


class MeshcatServer:
    """``meshcat.servers.zmqserver`` in a subprocess, listening on 127.0.0.1 only."""

    def __init__(self, timeout: float = 30.0) -> None:
        meshcat = import_meshcat()
        env = dict(os.environ)  # as meshcat does: find meshcat even if it was put on sys.path by hand
        env["PYTHONPATH"] = os.pathsep.join(
            p for p in (str(Path(meshcat.__file__).parents[1]), env.get("PYTHONPATH", "")) if p
        )
        self.proc = subprocess.Popen(
            [sys.executable, "-u", "-c", _SERVER_CODE],
            env=env,
            stdin=subprocess.DEVNULL,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            start_new_session=True,  # a Ctrl-C in the terminal reaches us, and we stop the server
        )
        self._lines: queue.Queue[str | None] = queue.Queue()
        self._tail: collections.deque[str] = collections.deque(maxlen=20)
        self._started = False
        self._drainer = threading.Thread(target=self._drain, daemon=True)
        self._drainer.start()
        urls: dict[str, str] = {}
        deadline = time.monotonic() + timeout
        try:
            while len(urls) < 2:
                try:
                    line = self._lines.get(timeout=max(deadline - time.monotonic(), 0.01))
                except queue.Empty:
                    raise MotionoptError(f"the meshcat server did not start within {timeout:.0f} s") from None
                if line is None:
                    self.proc.wait()
                    tail = " | ".join(self._tail)
                    raise MotionoptError(f"the meshcat server exited (code {self.proc.returncode}): {tail}")
                for key in ("zmq_url", "web_url"):
                    if line.startswith(key + "="):
                        urls[key] = line[len(key) + 1 :]
        except BaseException:
            self.close()
            raise
        self._started = True
        self.zmq_url, self.web_url = urls["zmq_url"], urls["web_url"]

    def _drain(self) -> None:
        for raw in self.proc.stdout:
            line = raw.decode("utf-8", "replace").strip()
            self._tail.append(line)
            if not self._started:
                self._lines.put(line)
        self._lines.put(None)
        self.proc.stdout.close()

    def close(self) -> None:
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(timeout=5)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        self._drainer.join(timeout=2)

    def __enter__(self) -> MeshcatServer:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __del__(self) -> None:
        with contextlib.suppress(Exception):
            self.close()
