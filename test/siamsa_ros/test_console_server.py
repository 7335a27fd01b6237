"""The console's web side against a recording bridge double: every good request reaches the
bridge once, every bad one gets a clear HTTP error and reaches nothing."""

import asyncio
import json
import struct

import pytest
from aiohttp.test_utils import TestClient, TestServer

from siamsa_core.errors import ConfigError
from siamsa_ros.console.bridge import (ConsoleSettings, Snapshot, display_image, is_loopback,
                                       rate_gate)
from siamsa_ros.console.requests import MAX_BODY_BYTES
from siamsa_ros.console.server import ACK_TIMEOUT_S, ConsoleServer

TOKEN = 'a-long-enough-token-0123'


class FakeBridge:
    """What the server needs of :class:`ConsoleBridge`, recording every call."""

    def __init__(self, image_wh=(800, 600), reset_answer=(True, 'tracking stopped')):
        self.listeners = []
        self.viewers = 0
        self.sent = []
        self.snap = Snapshot(jpeg=b'\xff\xd8jpeg', jpeg_stamp_ns=1_700_000_000_123_456_789,
                             image_wh=image_wh, frames=3, status={'status': 'idle'})
        self.reset_answer = reset_answer

    def snapshot(self):
        return self.snap

    def image_wh(self):
        return self.snap.image_wh

    def send_box(self, box, stamp_ns):
        self.sent.append(('box', box, stamp_ns))

    def send_point(self, point, stamp_ns):
        self.sent.append(('point', point, stamp_ns))

    def request_reset(self, done):
        self.sent.append(('reset',))
        if self.reset_answer is not None:
            done(*self.reset_answer)


def run(bridge, scenario, token=''):
    """Run ``await scenario(client)`` against a server on the bridge; return its result."""
    async def main():
        server = ConsoleServer(bridge, token)
        async with TestClient(TestServer(server.app)) as client:
            return await scenario(client)
    return asyncio.run(main())


async def post(client, path, body, headers=None):
    data = body if isinstance(body, (bytes, str)) else json.dumps(body)
    response = await client.post(path, data=data, headers={
        'Content-Type': 'application/json', **(headers or {})})
    return response.status, await response.json()


def test_box_point_and_reset_reach_the_bridge():
    bridge = FakeBridge()

    async def scenario(client):
        return [await post(client, '/api/box', {'box': [10, 20, 30, 40],
                                                'stamp_ns': '1700000000123456789'}),
                await post(client, '/api/point', {'point': [100.5, 200.25]}),
                await post(client, '/api/reset', {})]
    answers = run(bridge, scenario)
    assert [status for status, _ in answers] == [200, 200, 200]
    assert bridge.sent == [('box', (10.0, 20.0, 30.0, 40.0), 1_700_000_000_123_456_789),
                           ('point', (100.5, 200.25), 0), ('reset',)]
    assert answers[2][1]['message'] == 'tracking stopped'


@pytest.mark.parametrize('path, body, status, words', [
    ('/api/box', b'garbage', 400, 'not valid JSON'),
    ('/api/box', b'\xff\xfe', 400, 'not valid JSON'),
    ('/api/box', b'[1, 2, 3, 4]', 400, 'JSON object'),
    ('/api/box', {'box': [1, 2, 3]}, 400, '4 numbers'),
    ('/api/box', {'box': [1, 2, 3, 'x']}, 400, '4 numbers'),
    ('/api/box', {'box': [1, 2, True, 4]}, 400, '4 numbers'),
    ('/api/box', b'{"box": [1, 2, NaN, 4]}', 400, 'finite'),
    ('/api/box', b'{"box": [1, 2, Infinity, 4]}', 400, 'finite'),
    ('/api/box', {'box': [10, 10, 1, 40]}, 400, 'smaller than'),
    ('/api/box', {'box': [790, 10, 20, 40]}, 422, 'not inside'),
    ('/api/box', {'box': [-1, 10, 20, 40]}, 422, 'not inside'),
    ('/api/box', {'box': [10, 590, 20, 40]}, 422, 'not inside'),
    ('/api/box', {'box': [1e300, 10, 20, 40]}, 422, 'not inside'),
    ('/api/box', {'box': [1, 2, 3, 4], 'stamp_ns': -5}, 400, 'stamp_ns'),
    ('/api/box', {'box': [1, 2, 3, 4], 'stamp_ns': '12x'}, 400, 'stamp_ns'),
    ('/api/box', {'box': [1, 2, 3, 4], 'stamp_ns': 2 ** 64}, 400, 'stamp_ns'),
    ('/api/box', {'box': [1, 2, 3, 4], 'extra': 1}, 400, 'unknown field'),
    ('/api/point', {'point': [800, 10]}, 422, 'not inside'),
    ('/api/point', {'point': [10, -0.5]}, 422, 'not inside'),
    ('/api/point', {'point': [10]}, 400, '2 numbers'),
    ('/api/point', {'point': None}, 400, '2 numbers'),
    ('/api/reset', {'now': True}, 400, 'unknown field'),
    ('/api/reset', b'', 400, 'not valid JSON'),
])
def test_bad_requests_get_a_clear_error_and_change_nothing(path, body, status, words):
    bridge = FakeBridge()
    got_status, answer = run(bridge, lambda client: post(client, path, body))
    assert got_status == status, answer
    assert words in answer['error']
    assert bridge.sent == []


def test_huge_bodies_wrong_content_type_and_methods_are_refused():
    bridge = FakeBridge()

    async def scenario(client):
        huge = json.dumps({'box': [1, 2, 3, 4], 'pad': 'x' * (MAX_BODY_BYTES * 50)})
        big = await post(client, '/api/box', huge)
        plain = await client.post('/api/box', data=json.dumps({'box': [10, 20, 30, 40]}),
                                  headers={'Content-Type': 'text/plain'})
        form = await client.post('/api/reset', data={'a': '1'})
        get = await client.get('/api/box')
        return big, (plain.status, await plain.json()), form.status, get.status
    big, plain, form, get = run(bridge, scenario)
    assert big[0] == 413 and 'at most' in big[1]['error']
    assert plain[0] == 415 and 'application/json' in plain[1]['error']
    assert form == 415
    assert get == 405
    assert bridge.sent == []


def test_no_image_yet_is_a_conflict():
    bridge = FakeBridge(image_wh=None)
    status, answer = run(bridge, lambda client: post(client, '/api/box',
                                                     {'box': [1, 2, 3, 4]}))
    assert status == 409 and 'no image' in answer['error']
    assert bridge.sent == []


def test_cross_origin_requests_are_refused():
    bridge = FakeBridge()
    status, answer = run(bridge, lambda client: post(
        client, '/api/reset', {}, {'Origin': 'http://evil.example'}))
    assert status == 403 and 'cross-origin' in answer['error']
    assert bridge.sent == []


def test_reset_when_the_tracker_is_away_is_503():
    bridge = FakeBridge(reset_answer=(False, 'the tracker\'s service is not available'))
    status, answer = run(bridge, lambda client: post(client, '/api/reset', {}))
    assert status == 503 and 'not available' in answer['error']


def test_token_is_required_for_every_route():
    bridge = FakeBridge()

    async def scenario(client):
        page = await client.get('/')
        state = await client.get('/api/state')
        wrong = await post(client, '/api/box', {'box': [10, 20, 30, 40]},
                           {'Authorization': 'Bearer wrong-token-wrong-token'})
        socket = await client.get('/ws')
        good_page = await client.get('/', params={'token': TOKEN})
        good = await post(client, '/api/box', {'box': [10, 20, 30, 40]},
                          {'Authorization': f'Bearer {TOKEN}'})
        return page.status, state.status, wrong[0], socket.status, good_page.status, good[0]
    assert run(bridge, scenario, token=TOKEN) == (401, 401, 401, 401, 200, 200)
    assert bridge.sent == [('box', (10.0, 20.0, 30.0, 40.0), 0)]


def test_page_and_websocket_stream_frames_and_events():
    bridge = FakeBridge()

    async def scenario(client):
        page = await client.get('/')
        html = await page.text()
        script = await (await client.get('/console.js')).text()
        socket = await client.ws_connect('/ws')
        frame = await socket.receive_bytes(timeout=5)
        for listener in bridge.listeners:  # the ROS thread reports a status
            listener('status', {'status': 'tracking', 'score': 0.9})
        event = json.loads(await socket.receive_str(timeout=5))
        viewers = bridge.viewers
        await socket.close()
        return html, script, frame, event, viewers
    html, script, frame, event, viewers = run(bridge, scenario)
    assert '<canvas id="image"' in html and 'console.js' in html
    assert 'siamsaConsole' in script
    length = struct.unpack('>I', frame[:4])[0]
    header = json.loads(frame[4:4 + length])
    assert header == {'stamp_ns': '1700000000123456789', 'w': 800, 'h': 600,
                      'jpeg_w': 800, 'jpeg_h': 600}
    assert frame[4 + length:] == b'\xff\xd8jpeg'
    assert event == {'type': 'status', 'status': 'tracking', 'score': 0.9}
    assert viewers == 1


def test_the_next_image_waits_for_the_browsers_ack():
    bridge = FakeBridge()
    bridge.snap.jpeg_wh = (400, 300)

    async def scenario(client):
        socket = await client.ws_connect('/ws')
        first = await socket.receive_bytes(timeout=5)
        for listener in bridge.listeners:  # a new image while the first is not acked
            listener('frame', None)
        try:
            early = await socket.receive_bytes(timeout=0.4)
        except asyncio.TimeoutError:
            early = None
        await socket.send_str('{"type": "ack"}')
        after_ack = await socket.receive_bytes(timeout=5)
        for listener in bridge.listeners:  # never acked: sent anyway after ACK_TIMEOUT_S
            listener('frame', None)
        loop = asyncio.get_running_loop()
        start = loop.time()
        late = await socket.receive_bytes(timeout=5)
        waited = loop.time() - start
        await socket.close()
        return first, early, after_ack, late, waited
    first, early, after_ack, late, waited = run(bridge, scenario)
    length = struct.unpack('>I', first[:4])[0]
    header = json.loads(first[4:4 + length])
    assert (header['w'], header['h'], header['jpeg_w'], header['jpeg_h']) == (800, 600, 400, 300)
    assert early is None
    assert after_ack == first and late == first
    assert ACK_TIMEOUT_S * 0.5 <= waited <= ACK_TIMEOUT_S + 2.0


@pytest.mark.parametrize('shape, max_width, expected', [
    ((600, 800, 3), 640, (300, 400)), ((600, 800, 3), 0, (600, 800)),
    ((600, 800, 3), 800, (600, 800)), ((1080, 1920, 3), 640, (360, 640)),
    ((481, 641, 3), 640, (240, 320))])
def test_display_images_shrink_by_a_whole_factor(shape, max_width, expected):
    import numpy as np

    image = np.zeros(shape, np.uint8)
    image[::2] = 200  # rows alternate 200 / 0: an area average of 2x2 is 100
    shown = display_image(image, max_width)
    assert shown.shape[:2] == expected
    if expected != shape[:2]:
        assert abs(float(shown.mean()) - 100.0) < 1.0
    else:
        assert shown is image


@pytest.mark.parametrize('camera_hz, jitter_s, max_fps, lo, hi', [
    (10.0, 0.02, 10.0, 100, 100), (10.0, 0.0, 5.0, 50, 51), (30.0, 0.005, 10.0, 99, 101),
    (10.0, 0.0, 15.0, 100, 100)])
def test_the_rate_gate_sends_at_most_max_fps_and_keeps_a_camera_at_that_rate(
        camera_hz, jitter_s, max_fps, lo, hi):
    import numpy as np

    rng = np.random.default_rng(0)
    arrivals = np.arange(100 * camera_hz / 10) / camera_hz  # 10 s of images
    arrivals = np.sort(arrivals + rng.uniform(0, jitter_s, arrivals.size))
    next_s, sent = 0.0, 0
    for now_s in arrivals:
        due, next_s = rate_gate(float(now_s), next_s, max_fps)
        sent += due
    assert lo <= sent <= hi


def test_listening_beyond_loopback_needs_a_long_token():
    assert is_loopback('127.0.0.1') and is_loopback('::1') and is_loopback('localhost')
    assert is_loopback('127.0.0.2') and not is_loopback('0.0.0.0')
    assert not is_loopback('192.168.1.5')
    ConsoleSettings()  # loopback, no token: fine
    with pytest.raises(ConfigError, match='set a token'):
        ConsoleSettings(host='0.0.0.0')
    with pytest.raises(ConfigError, match='at least 16'):
        ConsoleSettings(host='0.0.0.0', token='short')
    assert ConsoleSettings(host='0.0.0.0', token=TOKEN).token == TOKEN


def test_the_bridge_subscribes_to_the_camera_only_while_a_browser_is_connected():
    import rclpy

    from siamsa_ros.console.bridge import ConsoleBridge

    context = rclpy.Context()
    rclpy.init(context=context)
    try:
        bridge = ConsoleBridge(context=context)

        def images():
            return [s for s in bridge.subscriptions if s.topic_name == bridge.image_topic]
        assert images() == []
        bridge.sync_image_subscription()
        assert images() == []
        bridge.viewers = 1
        bridge.sync_image_subscription()
        bridge.sync_image_subscription()
        assert len(images()) == 1
        bridge.viewers = 0
        bridge.sync_image_subscription()
        assert images() == []
        assert bridge.image_topic == '/image_raw'
        bridge.destroy_node()
    finally:
        rclpy.shutdown(context=context)


def test_the_compressed_transport_shows_the_cameras_jpeg_stream():
    import cv2
    import numpy as np
    import rclpy
    from rclpy.parameter import Parameter
    from sensor_msgs.msg import CompressedImage

    from siamsa_ros.console.bridge import ConsoleBridge

    context = rclpy.Context()
    rclpy.init(context=context)
    try:
        bridge = ConsoleBridge(context=context, parameter_overrides=[
            Parameter('image_transport', value='compressed')])
        assert bridge.image_topic == '/image_raw/compressed'
        bridge.viewers = 1
        bridge.sync_image_subscription()
        subscribed = [s for s in bridge.subscriptions if s.topic_name == bridge.image_topic]
        assert len(subscribed) == 1 and subscribed[0].msg_type is CompressedImage
        image = np.zeros((600, 800, 3), np.uint8)
        image[100:200, 300:420] = (0, 0, 255)
        msg = CompressedImage(format='jpeg', data=cv2.imencode('.jpg', image)[1].tobytes())
        msg.header.stamp.sec, msg.header.stamp.nanosec = 12, 345
        bridge._on_compressed(msg)
        snap = bridge.snapshot()
        assert snap.image_wh == (800, 600) and snap.jpeg_wh == (400, 300)
        assert snap.jpeg_stamp_ns == 12_000_000_345 and snap.frames == 1
        shown = cv2.imdecode(np.frombuffer(snap.jpeg, np.uint8), cv2.IMREAD_COLOR)
        assert shown[75, 180, 2] > 200 and shown[10, 10].max() < 30  # the red patch, halved
        # without a browser nothing is decoded; the size still comes from the header
        bridge.viewers = 0
        bridge._on_compressed(msg)
        assert bridge.snapshot().frames == 2
        # garbage is logged and not shown
        bridge.viewers = 1
        bridge._next_encode_s = 0.0
        bridge._on_compressed(CompressedImage(format='jpeg', data=b'not an image'))
        assert bridge.snapshot().jpeg == snap.jpeg
        bridge.destroy_node()
    finally:
        rclpy.shutdown(context=context)
    with pytest.raises(ConfigError, match='image_transport'):
        ConsoleSettings(image_transport='theora')


def test_the_console_lowers_its_own_priority_and_zero_leaves_it():
    import subprocess
    import sys

    code = ('import os, logging; from siamsa_ros.console.main import lower_priority; '
            'log = logging.getLogger("x"); before = os.nice(0); '
            'same = lower_priority(0, log); after = lower_priority(10, log); '
            'print(before, same, after)')
    out = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                         check=True).stdout.split()
    before, same, after = (int(v) for v in out)
    assert same == before and after == min(before + 10, 19)
    from siamsa_ros.console.bridge import ConsoleSettings

    assert ConsoleSettings().nice == 10
