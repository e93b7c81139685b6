"""A meshcat server bound to loopback only; run as `python -m blf_pin._meshcat_server`.

The stock `meshcat.servers.zmqserver` (meshcat 0.3.2) listens for browsers on every
interface and writes a line per browser connection to a pipe that nobody reads. This
launcher reuses its ZMQ <-> websocket bridge, but

- binds the ZMQ socket and the web port to 127.0.0.1, on ports the OS picks (no race);
- prints `zmq_url=...` and `web_url=...` once on stdout, then points stdout and stderr at
  /dev/null, so the parent may close its end of the pipe;
- exits when its stdin reaches end of file: the parent holds the write end, so the server
  never outlives the process that owns it (closing the pipe is the shutdown request);
- accepts, besides meshcat's commands, `blf_batch`: one ZMQ message carrying a whole frame
  of commands (see `pack_batch`), answered by one "ok". A frame of the live viewer is then
  one round trip instead of one per moving node.
"""

from __future__ import annotations

import os
import struct
import sys
from collections.abc import Iterable, Iterator

import tornado.httpserver
import tornado.ioloop
import tornado.netutil
import zmq
from meshcat.servers.tree import SceneTree
from meshcat.servers.zmqserver import ZMQWebSocketBridge

HOST = "127.0.0.1"
BATCH = b"blf_batch"
_HEADER = struct.Struct("<HHI")  # lengths of the command type, path and msgpack data


def pack_batch(commands: Iterable[tuple[bytes, bytes, bytes]]) -> bytes:
    """One payload for (type, path, msgpack data) commands: per command a header, then the three."""
    return b"".join(_HEADER.pack(len(c), len(p), len(d)) + c + p + d for c, p, d in commands)


def unpack_batch(payload: bytes) -> Iterator[list[bytes]]:
    offset, size = 0, _HEADER.size
    while offset < len(payload):
        lc, lp, ld = _HEADER.unpack_from(payload, offset)
        offset += size
        yield [payload[offset : offset + lc], payload[offset + lc : offset + lc + lp],
               payload[offset + lc + lp : offset + lc + lp + ld]]
        offset += lc + lp + ld


class _Mute:
    """Stands in for the REP socket while a batch runs: the batch gets one reply, not one each."""

    def send(self, *args: object, **kwargs: object) -> None:
        pass


class LoopbackBridge(ZMQWebSocketBridge):
    """The stock bridge with both sockets on 127.0.0.1 and OS-assigned ports."""

    def __init__(self) -> None:  # replaces the stock __init__, which binds 0.0.0.0
        self.host = HOST
        self.websocket_pool: set[object] = set()
        self.app = self.make_app()
        self.ioloop = tornado.ioloop.IOLoop.current()
        self.zmq_socket, self.zmq_stream, _ = self.setup_zmq(f"tcp://{HOST}:*")
        self.zmq_url = self.zmq_socket.getsockopt_string(zmq.LAST_ENDPOINT)
        sockets = tornado.netutil.bind_sockets(0, address=HOST)
        self.http_server = tornado.httpserver.HTTPServer(self.app)
        self.http_server.add_sockets(sockets)
        self.fileserver_port = sockets[0].getsockname()[1]
        self.web_url = f"http://{HOST}:{self.fileserver_port}/static/"
        self.tree = SceneTree()

    def handle_zmq(self, frames: list[bytes]) -> None:
        if frames[0] != BATCH:
            super().handle_zmq(frames)
            return
        socket, self.zmq_socket = self.zmq_socket, _Mute()
        try:
            for command in unpack_batch(frames[1] if len(frames) > 1 else b""):
                super().handle_zmq(command)
        finally:
            self.zmq_socket = socket
        self.zmq_socket.send(b"ok")


def main() -> None:
    bridge = LoopbackBridge()
    sys.stdout.write(f"zmq_url={bridge.zmq_url}\nweb_url={bridge.web_url}\n")
    sys.stdout.flush()
    devnull = os.open(os.devnull, os.O_WRONLY)
    os.dup2(devnull, 1)
    os.dup2(devnull, 2)

    stdin = sys.stdin.fileno()

    def on_stdin(fd: int, events: int) -> None:
        if not os.read(fd, 4096):  # end of file: the owner closed the pipe or died
            bridge.ioloop.stop()

    bridge.ioloop.add_handler(stdin, on_stdin, tornado.ioloop.IOLoop.READ | tornado.ioloop.IOLoop.ERROR)
    try:
        bridge.run()
    except KeyboardInterrupt:
        pass


if __name__ == "__main__":
    main()
