"""A meshcat server bound to one interface (default 127.0.0.1) that dies with its parent.

``python -m vservo.viz.server [--host 127.0.0.1] [--parent PID]`` prints ``zmq_url=...`` and
``web_url=...`` like ``meshcat-server``, but its web port listens on ``--host`` only (meshcat
0.3.2 listens on all interfaces, pitfall 3) and it exits when process ``--parent`` is gone,
so a killed client cannot leave it behind (pitfall 2).
"""

from __future__ import annotations

import argparse
import os
import sys

from vservo.experiments.output import process_alive


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m vservo.viz.server")
    parser.add_argument("--host", default="127.0.0.1", help="interface to listen on")
    parser.add_argument("--parent", type=int, help="exit when this process is gone")
    args = parser.parse_args(argv)

    import tornado.ioloop
    from meshcat.servers.zmqserver import ZMQWebSocketBridge

    class Bridge(ZMQWebSocketBridge):
        def make_app(self):
            app = super().make_app()
            listen = app.listen
            app.listen = lambda port, **kw: listen(port, address=self.host, **kw)
            return app

    bridge = Bridge(host=args.host)
    print(f"zmq_url={bridge.zmq_url}", flush=True)
    print(f"web_url={bridge.web_url}", flush=True)
    if args.parent:

        def check_parent() -> None:
            if not process_alive(args.parent) or os.getppid() != args.parent:
                tornado.ioloop.IOLoop.current().stop()

        tornado.ioloop.PeriodicCallback(check_parent, 500).start()
    try:
        bridge.run()
    except KeyboardInterrupt:
        pass
    return 0


if __name__ == "__main__":
    sys.exit(main())
