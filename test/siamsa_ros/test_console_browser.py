"""The console in a real browser: headless Chromium drags a box on the live image and the
tracker, a separate process, reports ``tracking`` over DDS; Reset brings it to ``idle``; a
click starts it again. Tracker and console run the ``ros2 run`` way from an install."""

import os

from test.siamsa_ros.browser import chromium_page, drag, require_chromium
from test.siamsa_ros.conftest import REPO_ROOT, installed_env
from test.siamsa_ros.console_rig import TARGET_SIZE_PX, RosSide, start_console
from test.siamsa_ros.processes import NodeProcess
from test.siamsa_ros.ros2_run import executable_path

ARTEFACT = os.path.join(REPO_ROOT, 'results', 'console', 'console_browser_test.png')


def _wait_status(ros, page, wanted, timeout_s, log):
    ok = ros.wait_for(lambda: ros.recorder.latest() == wanted, timeout_s)
    assert ok, (f'the tracker reports {ros.recorder.latest()!r} over DDS, not {wanted!r}; '
                f'page says {page.inner_text("#status")!r}, message '
                f'{page.inner_text("#message")!r}\n' + log())


def _assert_box_on_target(ros, page):
    """The box the page shows (camera px) has its centre on the target of its image."""
    box, stamp = page.evaluate('[window.siamsaConsole.box, window.siamsaConsole.boxStamp]')
    x, y = ros.camera.target_at(stamp)
    centre = (box[0] + box[2] / 2, box[1] + box[3] / 2)
    target = (x + TARGET_SIZE_PX / 2, y + TARGET_SIZE_PX / 2)
    assert abs(centre[0] - target[0]) < TARGET_SIZE_PX / 2 and \
        abs(centre[1] - target[1]) < TARGET_SIZE_PX / 2, (box, target)


def test_browser_drag_starts_tracking_and_reset_stops_it(install_prefix, tmp_path):
    require_chromium()
    env = installed_env(install_prefix)
    prefix = env['AMENT_PREFIX_PATH']
    tracker_cmd = [executable_path('siamsa_ros', 'tracker', prefix), '--ros-args',
                   '-p', 'threads:=1', '-p', 'object_width_m:=0.3',
                   # a drag takes seconds on a loaded machine: keep its image (docs/operator.md)
                   '-p', 'frame_buffer_size:=50']
    console_cmd = [executable_path('siamsa_ros', 'console', prefix), '--ros-args',
                   '-p', 'port:=0']
    ros = RosSide(rate_hz=10.0)
    try:
        with NodeProcess(tracker_cmd, str(tmp_path / 'tracker.log'), env) as tracker:
            console, url = start_console(console_cmd, str(tmp_path / 'console.log'), env)
            with console:
                def logs():
                    return ('--- tracker ---\n' + tracker.log()[-3000:] + '\n--- console ---\n'
                            + console.log()[-3000:])
                ros.camera.start()
                assert ros.wait_for(lambda: ros.recorder.latest() == 'idle', 120), logs()
                with chromium_page(tmp_path / 'profile') as page:
                    page.goto(url)
                    assert ros.wait_for(lambda: page.evaluate(
                        'window.siamsaConsole.drawn') > 2, 30), 'the page drew no image'
                    assert page.evaluate('[window.siamsaConsole.w, window.siamsaConsole.h]') \
                        == [800, 600]
                    # where the target is in the image on screen (the page lags the camera)
                    x, y = ros.camera.target_at(page.evaluate('window.siamsaConsole.imageStamp'))
                    drag(page, '#image', (x - 2, y - 2),
                         (x + TARGET_SIZE_PX + 2, y + TARGET_SIZE_PX + 2))
                    _wait_status(ros, page, 'tracking', 30, logs)
                    assert ros.wait_for(lambda: page.inner_text('#status') == 'tracking', 10)
                    ros.wait_for(lambda: False, 1.5)  # a few tracked frames on the plots
                    _assert_box_on_target(ros, page)
                    os.makedirs(os.path.dirname(ARTEFACT), exist_ok=True)
                    page.screenshot(path=ARTEFACT)
                    print(f'console screenshot: {ARTEFACT}')
                    assert page.inner_text('#message') == ''

                    page.click('#reset')
                    _wait_status(ros, page, 'idle', 30, logs)
                    assert ros.wait_for(lambda: page.inner_text('#status') == 'idle', 10)

                    x, y = ros.camera.target_at(page.evaluate('window.siamsaConsole.imageStamp'))
                    centre = (x + TARGET_SIZE_PX / 2, y + TARGET_SIZE_PX / 2)
                    drag(page, '#image', centre, centre, steps=1)  # a click
                    _wait_status(ros, page, 'tracking', 30, logs)
                    assert 'init point' in tracker.log(), logs()
                    assert ros.wait_for(lambda: page.inner_text('#status') == 'tracking', 10)
                    ros.wait_for(lambda: False, 1.5)
                    _assert_box_on_target(ros, page)
                ros.camera.stop()
                assert console.interrupt() == 0, logs()
            assert tracker.interrupt() == 0, tracker.log()
    finally:
        ros.close()


def test_console_refuses_other_addresses_without_a_token():
    import subprocess

    from test.siamsa_ros.processes import siamsa_command

    proc = subprocess.run(siamsa_command('console', '--ros-args', '-p', 'host:=0.0.0.0'),
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2, proc.stderr
    assert 'set a token' in proc.stderr and 'Traceback' not in proc.stderr
    proc = subprocess.run(siamsa_command('console', '--ros-args', '-p', 'host:=0.0.0.0',
                                         '-p', 'token:=short'),
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2 and 'at least 16' in proc.stderr, proc.stderr
