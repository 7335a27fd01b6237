"""The console's web side (aiohttp): the page, its control requests and a WebSocket of updates.

Routes:

- ``GET /``: the page (``static/index.html``); ``GET /console.js``: its script.
- ``GET /api/state``: JSON snapshot (image size, frames seen, latest status and box).
- ``POST /api/box`` ``{"box": [x, y, w, h], "stamp_ns": n}``: start tracking that box.
- ``POST /api/point`` ``{"point": [u, v], "stamp_ns": n}``: start tracking around the click.
- ``POST /api/reset`` ``{}``: stop tracking (the tracker's ``~/reset``).
- ``GET /ws``: WebSocket; text messages are JSON events (``status``, ``box``, ``position``),
  binary ones are images: a 4-byte big-endian header length, a JSON header (``stamp_ns`` as
  a string, ``w``, ``h``: the camera image's size, the frame of boxes and clicks; ``jpeg_w``,
  ``jpeg_h``: the JPEG's, smaller when the console shrinks images for display) and the JPEG.
  The page answers every image it has drawn with the text ``{"type": "ack"}``; the next image
  is sent after the ack (or :data:`ACK_TIMEOUT_S` without one), so a browser that falls
  behind gets fewer images instead of a queue of stale ones.

Safety: control requests must be ``application/json`` (so another web site's page cannot send
one without a CORS preflight, which this server never grants), at most
:data:`~siamsa_ros.console.requests.MAX_BODY_BYTES`, and a request whose ``Origin`` is not
this server is refused (403). With a token every request needs it (``Authorization: Bearer
<token>`` or ``?token=``), else 401. A refused request changes nothing and gets
``{"error": message}`` with its HTTP status.
"""

from __future__ import annotations

import asyncio
import hmac
import json
import logging
import os
import struct
from typing import Any, Optional, Set
from urllib.parse import urlsplit

from aiohttp import WSMsgType, web

from siamsa_ros.console.requests import (MAX_BODY_BYTES, RequestError, box_request,
                                         empty_request, parse_body, point_request)

_LOG = logging.getLogger(__name__)
STATIC_DIR = os.path.join(os.path.dirname(os.path.abspath(__file__)), 'static')
# Events a slow browser may fall behind by before the oldest are dropped.
MAX_QUEUED_EVENTS = 256
# Seconds an image waits for the browser's ack of the previous one before it is sent anyway
# (a page that never acks still gets an image a second).
ACK_TIMEOUT_S = 1.0
ACK_MESSAGE = '{"type": "ack"}'


def error_response(status: int, message: str) -> web.Response:
    """A JSON ``{"error": message}`` response with ``status``."""
    return web.json_response({'error': message}, status=status)


class Viewer:
    """One connected browser: pending JSON events and whether a new image waits."""

    def __init__(self) -> None:
        self.events: list = []
        self.frame_pending = False
        self.acked = True  # the browser has drawn the last image sent (or none was sent)
        self.sent_s = 0.0  # loop time of the last image sent
        self.wake = asyncio.Event()

    def may_send_frame(self, now_s: float) -> bool:
        """Whether an image may go now: acked, or the ack is :data:`ACK_TIMEOUT_S` late."""
        return self.acked or now_s - self.sent_s >= ACK_TIMEOUT_S

    def push(self, kind: str, payload: Any) -> None:
        """Queue an event (event-loop thread only)."""
        if kind == 'frame':
            self.frame_pending = True
        else:
            self.events.append({'type': kind, **payload})
            del self.events[:-MAX_QUEUED_EVENTS]
        self.wake.set()


class ConsoleServer:
    """The aiohttp application around a bridge.

    The bridge is a :class:`~siamsa_ros.console.bridge.ConsoleBridge` or a test double with the
    same methods.
    """

    def __init__(self, bridge: Any, token: str = '', history_s: float = 20.0) -> None:
        self.bridge = bridge
        self.token = token
        self.history_s = history_s
        self.viewers: Set[Viewer] = set()
        self.loop: Optional[asyncio.AbstractEventLoop] = None
        self.app = web.Application(client_max_size=MAX_BODY_BYTES,
                                   middlewares=[self._guard])
        self.app.add_routes([web.get('/', self._index), web.get('/console.js', self._script),
                             web.get('/api/state', self._state),
                             web.post('/api/box', self._box), web.post('/api/point', self._point),
                             web.post('/api/reset', self._reset), web.get('/ws', self._ws)])
        self.app.on_startup.append(self._on_startup)
        bridge.listeners.append(self._from_ros)

    async def _on_startup(self, app: web.Application) -> None:
        self.loop = asyncio.get_running_loop()

    def _from_ros(self, kind: str, payload: Any) -> None:
        """Called from the ROS thread: hand the event to every viewer in the loop's thread."""
        loop = self.loop
        if loop is None or loop.is_closed():
            return
        try:
            loop.call_soon_threadsafe(self._fan_out, kind, payload)
        except RuntimeError:  # the loop closed meanwhile (shutdown)
            pass

    def _fan_out(self, kind: str, payload: Any) -> None:
        for viewer in list(self.viewers):
            viewer.push(kind, payload)

    # -- safety ----------------------------------------------------------------------------
    @web.middleware
    async def _guard(self, request: web.Request, handler):
        origin = request.headers.get('Origin')
        if origin is not None and urlsplit(origin).netloc != request.host:
            return error_response(403, f'cross-origin request from {origin} refused')
        if self.token:
            given = request.query.get('token', '')
            header = request.headers.get('Authorization', '')
            if header.startswith('Bearer '):
                given = header[len('Bearer '):]
            if not hmac.compare_digest(given.encode(), self.token.encode()):
                return error_response(401, 'missing or wrong token')
        try:
            return await handler(request)
        except RequestError as exc:
            return error_response(exc.status, exc.message)
        except web.HTTPRequestEntityTooLarge:
            return error_response(413, f'request body too large; at most {MAX_BODY_BYTES} '
                                       'bytes')

    async def _body(self, request: web.Request) -> dict:
        if request.content_length is not None and request.content_length > MAX_BODY_BYTES:
            raise RequestError(413, f'request body of {request.content_length} bytes; at '
                                    f'most {MAX_BODY_BYTES}')
        raw = await request.content.read(MAX_BODY_BYTES + 1)
        return parse_body(raw, request.content_type)

    # -- routes ----------------------------------------------------------------------------
    async def _index(self, request: web.Request) -> web.StreamResponse:
        return web.FileResponse(os.path.join(STATIC_DIR, 'index.html'),
                                headers={'Cache-Control': 'no-store'})

    async def _script(self, request: web.Request) -> web.StreamResponse:
        return web.FileResponse(os.path.join(STATIC_DIR, 'console.js'),
                                headers={'Cache-Control': 'no-store'})

    async def _state(self, request: web.Request) -> web.Response:
        snap = self.bridge.snapshot()
        return web.json_response({'image_wh': snap.image_wh, 'frames': snap.frames,
                                  'status': snap.status, 'box': snap.box,
                                  'history_s': self.history_s})

    async def _box(self, request: web.Request) -> web.Response:
        box, stamp_ns = box_request(await self._body(request), self.bridge.image_wh())
        self.bridge.send_box(box, stamp_ns)
        return web.json_response({'sent': 'box', 'box': box, 'stamp_ns': str(stamp_ns)})

    async def _point(self, request: web.Request) -> web.Response:
        point, stamp_ns = point_request(await self._body(request), self.bridge.image_wh())
        self.bridge.send_point(point, stamp_ns)
        return web.json_response({'sent': 'point', 'point': point, 'stamp_ns': str(stamp_ns)})

    async def _reset(self, request: web.Request) -> web.Response:
        empty_request(await self._body(request))
        loop = asyncio.get_running_loop()
        answer = loop.create_future()

        def done(success: bool, message: str) -> None:
            def settle() -> None:
                if not answer.done():
                    answer.set_result((success, message))
            loop.call_soon_threadsafe(settle)

        self.bridge.request_reset(done)
        try:
            success, message = await asyncio.wait_for(answer, 5.0)
        except asyncio.TimeoutError:
            return error_response(504, 'the tracker did not answer the reset in 5 s')
        if not success:
            return error_response(503, message)
        return web.json_response({'sent': 'reset', 'message': message})

    async def _ws(self, request: web.Request) -> web.WebSocketResponse:
        socket = web.WebSocketResponse(heartbeat=20.0, max_msg_size=MAX_BODY_BYTES)
        await socket.prepare(request)
        viewer = Viewer()
        self.viewers.add(viewer)
        self.bridge.viewers += 1
        reader = asyncio.ensure_future(self._drain(socket, viewer))
        reader.add_done_callback(lambda _: viewer.wake.set())
        loop = asyncio.get_running_loop()
        try:
            viewer.push('frame', None)  # the latest image at once, if there is one
            while not socket.closed and not reader.done():
                try:
                    # An image held back for the ack is sent at the latest after the timeout.
                    await asyncio.wait_for(viewer.wake.wait(), ACK_TIMEOUT_S
                                           if viewer.frame_pending else None)
                except asyncio.TimeoutError:
                    pass
                viewer.wake.clear()
                events, viewer.events = viewer.events, []
                for event in events:
                    await socket.send_str(json.dumps(event))
                if viewer.frame_pending and viewer.may_send_frame(loop.time()):
                    viewer.frame_pending = False
                    snap = self.bridge.snapshot()
                    if snap.jpeg is not None:
                        jpeg_wh = snap.jpeg_wh or snap.image_wh
                        header = json.dumps({'stamp_ns': str(snap.jpeg_stamp_ns),
                                             'w': snap.image_wh[0], 'h': snap.image_wh[1],
                                             'jpeg_w': jpeg_wh[0],
                                             'jpeg_h': jpeg_wh[1]}).encode()
                        viewer.acked, viewer.sent_s = False, loop.time()
                        await socket.send_bytes(struct.pack('>I', len(header)) + header
                                                + snap.jpeg)
        except (ConnectionResetError, RuntimeError):
            pass  # the browser went away
        finally:
            self.viewers.discard(viewer)
            self.bridge.viewers -= 1
            reader.cancel()
            viewer.wake.set()
        return socket

    async def _drain(self, socket: web.WebSocketResponse, viewer: Viewer) -> None:
        """Read what the browser sends: its acks (anything else is ignored) and close frames."""
        async for message in socket:
            if message.type == WSMsgType.ERROR:
                break
            if message.type == WSMsgType.TEXT and message.data == ACK_MESSAGE:
                viewer.acked = True
                if viewer.frame_pending:
                    viewer.wake.set()


def run_server(server: ConsoleServer, host: str, port: int, announce=print) -> None:
    """Serve in this thread's own event loop until SIGINT / SIGTERM."""
    import signal

    async def serve() -> None:
        stop = asyncio.Event()
        loop = asyncio.get_running_loop()
        for number in (signal.SIGINT, signal.SIGTERM):
            loop.add_signal_handler(number, stop.set)
        runner = web.AppRunner(server.app, access_log=None, handle_signals=False)
        await runner.setup()
        site = web.TCPSite(runner, host, port)
        await site.start()
        sockets = site._server.sockets if site._server is not None else []
        bound = sockets[0].getsockname()[1] if sockets else port
        shown = f'[{host}]' if ':' in host else host
        announce(f'console: http://{shown}:{bound}/')
        try:
            await stop.wait()
        finally:
            await runner.cleanup()
    asyncio.run(serve())
