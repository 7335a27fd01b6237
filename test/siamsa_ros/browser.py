"""Headless Chromium (the distribution's package) driven by Playwright, for the console tests.

Playwright's own browser downloads are never used: the browser is ``/usr/bin/chromium`` (or
``$SIAMSA_CHROMIUM``), launched with a fresh profile and no background networking. Where it is
missing, :func:`require_chromium` fails under CI (``$CI`` set, as ``.ci/run`` does) and skips
with the reason elsewhere.
"""

import contextlib
import os
import shutil

import pytest

CHROMIUM = os.environ.get('SIAMSA_CHROMIUM', '/usr/bin/chromium')
CHROMIUM_ARGS = ['--headless', '--no-sandbox', '--disable-gpu', '--disable-quic',
                 '--no-first-run', '--disable-background-networking',
                 '--disable-component-update', '--disable-sync']


def chromium_problem():
    """Why the browser tests cannot run here, or None."""
    if not (os.path.isfile(CHROMIUM) and os.access(CHROMIUM, os.X_OK)):
        return (f'no Chromium at {CHROMIUM} (apt-get install chromium; .ci/run installs it)')
    try:
        import playwright.sync_api  # noqa: F401
    except ImportError as exc:
        return f'Playwright for Python is not installed ({exc}); see requirements.txt'
    return None


def require_chromium():
    """Fail under CI, skip elsewhere, when the browser or Playwright is missing."""
    problem = chromium_problem()
    if problem is None:
        return
    if os.environ.get('CI'):
        pytest.fail(f'browser test cannot run in CI: {problem}')
    pytest.skip(problem)


@contextlib.contextmanager
def chromium_page(profile_dir, width=1100, height=1000):
    """A Playwright page in a fresh headless Chromium (profile in ``profile_dir``)."""
    from playwright.sync_api import sync_playwright

    os.makedirs(profile_dir, exist_ok=True)
    with sync_playwright() as playwright:
        context = playwright.chromium.launch_persistent_context(
            str(profile_dir), executable_path=CHROMIUM, headless=True, args=CHROMIUM_ARGS,
            viewport={'width': width, 'height': height})
        try:
            page = context.pages[0] if context.pages else context.new_page()
            yield page
        finally:
            context.close()
            shutil.rmtree(profile_dir, ignore_errors=True)


def drag(page, selector, start_xy, end_xy, steps=8):
    """Drag with the mouse on element ``selector`` between two points in camera image px (the
    page's ``siamsaConsole.w`` / ``h``; the canvas itself may hold a shrunk image), converting
    them to page coordinates."""
    scale = page.evaluate(
        """(sel) => { const c = document.querySelector(sel); const r = c.getBoundingClientRect();
                      const s = window.siamsaConsole;
                      return [r.left, r.top, r.width / (s.w || c.width),
                              r.height / (s.h || c.height)]; }""",
        selector)
    left, top, sx, sy = scale

    def page_xy(xy):
        return left + xy[0] * sx, top + xy[1] * sy
    page.mouse.move(*page_xy(start_xy))
    page.mouse.down()
    page.mouse.move(*page_xy(end_xy), steps=steps)
    page.mouse.up()
