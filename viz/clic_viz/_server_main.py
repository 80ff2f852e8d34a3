"""Entry point of clic's Meshcat server: meshcat's ZMQ/web bridge, bound to 127.0.0.1 only.

meshcat 0.3.2 binds its ZMQ socket to 127.0.0.1 but its web server (tornado) to every
interface; this wrapper makes tornado listen on the loopback address as well.
"""

from __future__ import annotations

import os

import tornado.web

_listen = tornado.web.Application.listen


def _loopback_listen(self, port, address="", **kwargs):  # type: ignore[no-untyped-def]
    return _listen(self, port, address="127.0.0.1", **kwargs)


tornado.web.Application.listen = _loopback_listen  # type: ignore[method-assign]

if __name__ == "__main__":
    from meshcat.servers.zmqserver import main

    from clic.util.process import die_with_parent

    # a SIGKILL or SIGHUP of the script must not leave the server listening
    die_with_parent(int(os.environ.get("CLIC_PARENT_PID", os.getppid())))
    main()
