"""A real browser looks at the built documentation site (issue 20, item 5).

Headless Chromium (Debian's ``chromium``, driven by Playwright) opens the site's front page, one
notebook page, the report's page (which embeds it) and the report itself
(``casvoice-report.html``), over HTTP from localhost as a reader's browser would. Each page
must load without a console error, an uncaught exception or a failed request; every image on it
must have loaded (a decoded size) and must not be blank (its rendered pixels vary), and the page's
own screenshot must not be blank. The screenshots are kept in ``docs/_build/screenshots`` for a
person to look at.

The site is what ``python -m sphinx -W -b html docs docs/_build/html`` built (``.ci/run`` builds
it before the tests; ``CASVOICE_SITE`` points elsewhere). Nothing here builds it: a missing site,
Playwright or Chromium is a skip that names the command that provides it; ``.ci/run`` provides all
three, so in CI this runs.
"""

import functools
import http.server
import os
import shutil
import threading
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
SITE = Path(os.environ.get("CASVOICE_SITE", ROOT / "docs" / "_build" / "html"))
SHOTS = SITE.parent / "screenshots"

#: Chromium flags for a machine with no display and no network beyond localhost: without the
#: background-networking ones it keeps trying Google's hosts, refused here many times a start.
CHROMIUM_ARGS = [
    "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
    "--disable-background-networking", "--disable-component-update", "--disable-sync",
]

#: A rendered image counts as blank when its grey levels (0–255) vary by less than this: a page
#: of one colour gives 0, a figure's axes and text give tens.
BLANK_STD = 2.0


def _chromium():
    path = os.environ.get("CASVOICE_CHROMIUM") or shutil.which("chromium")
    if not path:
        pytest.skip("no Chromium: `apt-get install chromium` (Debian) or set CASVOICE_CHROMIUM")
    return path


def _pages():
    """(name, path below the site) of the three pages the issue names."""
    if not (SITE / "index.html").is_file():
        pytest.skip(f"the site is not built at {SITE}: "
                    "python -m pip install '.[docs]' && "
                    "python -m sphinx -W -b html docs docs/_build/html")
    notebooks = sorted(p for p in SITE.rglob("*.html")
                       if p.stem.startswith("01_glottis"))
    assert notebooks, f"no page of notebooks/01_glottis.ipynb under {SITE}"
    for page in ("report.html", "casvoice-report.html"):
        assert (SITE / page).is_file(), (f"no {page} under {SITE}: the docs build runs "
                                         "`casvoice report` (CASVOICE_DOCS_REPORT=skip skips it)")
    return [("front", Path("index.html")),
            ("notebook", notebooks[0].relative_to(SITE)),
            ("report page", Path("report.html")),
            ("report", Path("casvoice-report.html"))]


@pytest.fixture(scope="module")
def server():
    """The built site over HTTP on a free localhost port."""
    handler = functools.partial(_QuietHandler, directory=str(SITE))
    httpd = http.server.ThreadingHTTPServer(("127.0.0.1", 0), handler)
    thread = threading.Thread(target=httpd.serve_forever, daemon=True)
    thread.start()
    yield f"http://127.0.0.1:{httpd.server_address[1]}"
    httpd.shutdown()


class _QuietHandler(http.server.SimpleHTTPRequestHandler):
    def log_message(self, *args):  # pytest shows failures; the access log is noise
        pass


@pytest.fixture(scope="module")
def browser():
    sync_api = pytest.importorskip(
        "playwright.sync_api", reason="no Playwright: python -m pip install '.[browser]'")
    executable = _chromium()
    with sync_api.sync_playwright() as p:
        b = p.chromium.launch(executable_path=executable, args=CHROMIUM_ARGS)
        yield b
        b.close()


def _grey_std(png_bytes):
    """Standard deviation of the grey levels (0–255) of a PNG."""
    import io

    from matplotlib import image

    rgb = image.imread(io.BytesIO(png_bytes), format="png")[..., :3]
    return float(np.std(rgb.mean(axis=-1)) * 255.0)


def test_blank_detector_tells_blank_from_drawn():
    """The criterion itself, on images made here: one colour is blank, a drawn line is not."""
    import io

    from matplotlib import pyplot as plt

    def png(draw):
        fig, ax = plt.subplots(figsize=(2, 2), dpi=50)
        ax.set_axis_off()
        if draw:
            ax.plot([0, 1], [0, 1], lw=3, color="k")
        buf = io.BytesIO()
        fig.savefig(buf, format="png")
        plt.close(fig)
        return buf.getvalue()

    assert _grey_std(png(False)) < BLANK_STD < _grey_std(png(True))


@pytest.mark.parametrize("which", ["front", "notebook", "report page", "report"])
def test_page_loads_clean_and_its_images_are_drawn(which, server, browser):
    page_path = dict(_pages())[which]
    page = browser.new_page(viewport={"width": 1280, "height": 900})
    problems = []
    page.on("console", lambda m: m.type == "error" and problems.append(f"console: {m.text}"))
    page.on("pageerror", lambda e: problems.append(f"uncaught: {e}"))
    page.on("requestfailed",
            lambda r: problems.append(f"request failed: {r.url} ({r.failure})"))
    # The site must stand on its own: a request off this machine is a failure (and in CI would
    # hang on the closed network), so it is refused at once and reported.
    page.route(lambda url: not url.startswith(server),
               lambda route: (problems.append(f"external request: {route.request.url}"),
                              route.abort()))
    response = page.goto(f"{server}/{page_path.as_posix()}", wait_until="load")
    assert response is not None and response.ok, f"{page_path}: HTTP {response and response.status}"
    page.wait_for_load_state("networkidle")

    SHOTS.mkdir(parents=True, exist_ok=True)
    shot = page.screenshot(path=str(SHOTS / f"{which.replace(' ', '-')}.png"), full_page=True)
    assert _grey_std(shot) > BLANK_STD, f"{page_path}: the page renders blank"

    images = page.locator("img")
    n = images.count()
    if which in ("notebook", "report"):
        assert n > 0, f"{page_path}: no figure on the page"
    for i in range(n):
        img = images.nth(i)
        src = img.get_attribute("src") or ""
        if not img.evaluate("e => e.complete && e.naturalWidth > 0"):
            problems.append(f"image did not load: {src[:80]}")
        elif img.is_visible() and img.bounding_box()["width"] >= 32:
            img.scroll_into_view_if_needed()
            std = _grey_std(img.screenshot())
            if std <= BLANK_STD:
                problems.append(f"image is blank (grey std {std:.2f}): {src[:80]}")
    page.close()
    assert not problems, f"{page_path}:\n" + "\n".join(problems)
