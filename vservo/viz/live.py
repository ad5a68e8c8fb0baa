"""Live Meshcat playback of a result, paced to the wall clock.

:class:`LiveServer` starts a meshcat server subprocess (:mod:`vservo.viz.server`) bound to
127.0.0.1 and connects a ``meshcat.Visualizer`` to it; leaving the ``with`` block, an
exception, Ctrl-C or SIGTERM (during :func:`play_live`) kills the server, and the server
also exits on its own when its parent process is gone (pitfall 2 of ``design/meshcat.md``).
The viewer's ``wait()`` is never used bare: :meth:`LiveServer.wait_for_browser` polls and
reconnects the socket afterwards (pitfall 1); every request times out instead of hanging.

>>> from vservo.viz import play_live
>>> play_live(result, speed=2.0)        # doctest: +SKIP
vservo: viewer at http://127.0.0.1:7000/static/ (Ctrl-C to quit)
"""

from __future__ import annotations

import os
import select
import signal
import subprocess
import sys
import threading
import time
from typing import TextIO

from vservo.simulation.results import Result
from vservo.viz.replay import make_replay
from vservo.viz.scene import DEFAULT_FPS, Scene, import_meshcat

__all__ = ["LiveServer", "play_live"]

START_TIMEOUT = 30.0  # s for the server to print its URLs
REQUEST_TIMEOUT_MS = 15000  # a request to a dead server raises instead of hanging


class LiveServer:
    """A meshcat server on ``host`` (default loopback) and a visualizer connected to it.

    Attributes (after :meth:`start`)
    --------------------------------
    process : subprocess.Popen — the server; ``zmq_url``, ``web_url`` : str;
    visualizer : meshcat.Visualizer.
    """

    def __init__(self, host: str = "127.0.0.1") -> None:
        self.host = host
        self.process: subprocess.Popen | None = None
        self.visualizer = None
        self.zmq_url = self.web_url = None

    def start(self) -> LiveServer:
        meshcat = import_meshcat()
        from meshcat.visualizer import ViewerWindow

        cmd = [
            sys.executable,
            "-u",
            "-m",
            "vservo.viz.server",
            "--host",
            self.host,
            "--parent",
            str(os.getpid()),
        ]
        self.process = subprocess.Popen(
            cmd, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, start_new_session=True
        )
        try:
            urls = self._read_urls()
            self.zmq_url, self.web_url = urls["zmq_url"], urls["web_url"]
            window = ViewerWindow.__new__(ViewerWindow)  # no second server, no print
            window.server_proc, window.zmq_url, window.web_url = None, self.zmq_url, self.web_url
            self._window = window
            self._connect()
            self.visualizer = meshcat.Visualizer(window=window)
        except BaseException:
            self.close()
            raise
        return self

    def _read_urls(self) -> dict[str, str]:
        """The ``zmq_url=`` / ``web_url=`` lines, read unbuffered from the server's stdout."""
        assert self.process is not None and self.process.stdout is not None
        urls: dict[str, str] = {}
        fd = self.process.stdout.fileno()
        buffer = b""
        deadline = time.monotonic() + START_TIMEOUT
        while len(urls) < 2:
            left = deadline - time.monotonic()
            if left <= 0:
                raise RuntimeError(f"the meshcat server did not start in {START_TIMEOUT:g} s")
            ready, _, _ = select.select([fd], [], [], min(left, 0.5))
            chunk = os.read(fd, 4096) if ready else b""
            if not chunk and self.process.poll() is not None:
                raise RuntimeError(
                    f"the meshcat server exited with status {self.process.returncode}"
                )
            buffer += chunk
            *lines, buffer = buffer.split(b"\n")
            for line in lines:
                key, _, value = line.decode("utf-8", "replace").strip().partition("=")
                if key in ("zmq_url", "web_url"):
                    urls[key] = value
        return urls

    def _connect(self) -> None:
        import zmq

        old = getattr(self._window, "zmq_socket", None)
        if old is not None:
            old.close(linger=0)
        self._window.connect_zmq()
        self._window.zmq_socket.setsockopt(zmq.RCVTIMEO, REQUEST_TIMEOUT_MS)
        self._window.zmq_socket.setsockopt(zmq.SNDTIMEO, REQUEST_TIMEOUT_MS)
        self._window.zmq_socket.setsockopt(zmq.LINGER, 0)

    def wait_for_browser(self, poll: float = 0.2) -> None:
        """Block until a browser tab is connected (interruptible), then reconnect (pitfall 1)."""
        sock = self._window.zmq_socket
        sock.send(b"wait")
        while not sock.poll(int(poll * 1000)):
            pass
        sock.recv()
        self._connect()

    def close(self) -> None:
        """Close the socket and kill the server; waits until it is gone. Idempotent."""
        window = getattr(self, "_window", None)
        if window is not None and getattr(window, "zmq_socket", None) is not None:
            window.zmq_socket.close(linger=0)
            window.zmq_socket = None
        proc, self.process = self.process, None
        if proc is None:
            return
        if proc.poll() is None:
            proc.terminate()
            try:
                proc.wait(timeout=3.0)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
        if proc.stdout is not None:
            proc.stdout.close()

    def __enter__(self) -> LiveServer:
        return self.start() if self.process is None else self

    def __exit__(self, *exc) -> None:
        self.close()


def _raise_interrupt(signum, frame) -> None:
    raise KeyboardInterrupt(f"signal {signum}")


def play_live(
    result: Result,
    *,
    speed: float = 1.0,
    fps: float = DEFAULT_FPS,
    hold: bool = True,
    wait: bool = False,
    host: str = "127.0.0.1",
    stream: TextIO | None = None,
    scene: Scene | None = None,
    **scene_args,
) -> str:
    """Play ``result`` in a live meshcat viewer at ``speed`` × real time.

    Frames (``fps`` per simulated second) are shown when their wall-clock time comes; frames
    that are already late are dropped, so playback keeps pace. Afterwards, with ``hold``, the
    whole run is loaded as an animation (play / pause / scrub in the *Animations* panel) and
    the server stays up until Ctrl-C or SIGTERM; ``wait`` first waits for a browser tab.

    Returns ``"finished"`` or ``"interrupted"`` (Ctrl-C / SIGTERM). The server is killed in
    every case.
    """
    if not speed > 0:
        raise ValueError(f"speed must be > 0, got {speed!r}")
    stream = stream or sys.stderr
    scene = scene or make_replay(result, fps=fps, **scene_args)
    frames = scene.frames
    main_thread = threading.current_thread() is threading.main_thread()
    previous = signal.signal(signal.SIGTERM, _raise_interrupt) if main_thread else None
    server = LiveServer(host)
    try:
        server.start()
        stream.write(f"vservo: viewer at {server.web_url} (Ctrl-C to quit)\n")
        stream.flush()
        vis = server.visualizer
        scene.load(vis)
        if wait:
            stream.write("vservo: waiting for a browser tab...\n")
            stream.flush()
            server.wait_for_browser()
        start = time.perf_counter()
        shown = 0
        for k in range(len(frames)):
            due = start + (frames.t[k] - frames.t[0]) / speed
            now = time.perf_counter()
            if k + 1 < len(frames) and now > start + (frames.t[k + 1] - frames.t[0]) / speed:
                continue  # late: drop this frame
            if due > now:
                time.sleep(due - now)
            scene.show(vis, k)
            shown += 1
        stream.write(
            f"vservo: played {frames.t[-1] - frames.t[0]:.2f} s at {speed:g}x "
            f"({shown}/{len(frames)} frames)\n"
        )
        if hold:
            vis.set_animation(scene.animation(vis), play=False)
            stream.write(
                "vservo: the run is loaded in the viewer's Animations panel; Ctrl-C to quit\n"
            )
            stream.flush()
            while True:
                time.sleep(0.5)
        return "finished"
    except KeyboardInterrupt:
        return "interrupted"
    finally:
        server.close()
        if main_thread:
            signal.signal(signal.SIGTERM, previous)
