"""The report pages in a real browser: headless Chromium (Debian's chromium + chromium-driver)
driven by selenium. For each kind: the page loads from file:// with no console error and no failed
request, every image has a natural size; for the kinds with an animation (all but a calibration)
play changes the animation's canvas (its pixels, not a readout), and the scrubber moves the arm. Screenshots are kept in tmp_path; with
WHEELCHAIR_REPORT_SCREENSHOTS=1 they are also written to docs/report_<kind>.png for the README."""

from __future__ import annotations

import json
import os
import shutil
import time
from pathlib import Path

import pytest
import report_fixtures as fx
from selenium.webdriver.support.ui import WebDriverWait

CHROMIUM, DRIVER = Path("/usr/bin/chromium"), Path("/usr/bin/chromedriver")
pytestmark = [pytest.mark.timeout(600),
              pytest.mark.skipif(not (CHROMIUM.exists() and DRIVER.exists()),
                                 reason="no /usr/bin/chromium and /usr/bin/chromedriver: install Debian's chromium "
                                        "and chromium-driver (apt-get install chromium chromium-driver; .ci/run does)")]
KINDS = ("stroke", "inverse", "trial", "bag", "search", "calibration")
ANIMATED = ("stroke", "inverse", "trial", "bag", "search")
"""The kinds with a stroke animation (a calibration has none: nothing moves)."""
DOCS = fx.ROOT / "docs"


@pytest.fixture(scope="module")
def driver(tmp_path_factory):
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    opts = webdriver.ChromeOptions()
    for a in ("--headless=new", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
              "--disable-component-update", "--disable-sync", "--no-first-run", "--window-size=1100,1300",
              f"--user-data-dir={tmp_path_factory.mktemp('chromium-profile')}"):
        opts.add_argument(a)
    opts.binary_location = str(CHROMIUM)
    opts.set_capability("goog:loggingPrefs", {"browser": "ALL", "performance": "ALL"})
    d = webdriver.Chrome(service=Service(str(DRIVER)), options=opts)     # never Selenium Manager's download
    d.set_page_load_timeout(120)
    d.get("about:blank")                   # the new-tab page's own requests end before the first report
    yield d
    d.quit()


def canvas(d) -> str:
    return d.execute_script("return document.getElementById('anim-canvas').toDataURL('image/png');")


def changes(d, before: str, within: float = 20.0) -> bool:
    """Whether the canvas differs from ``before`` within ``within`` s (a busy machine may render
    few animation frames; the wait ends at the first change)."""
    deadline = time.monotonic() + within
    while time.monotonic() < deadline:
        time.sleep(0.1)
        if canvas(d) != before:
            return True
    return False


def failed_requests(d, page: str) -> list[str]:
    """The requests of ``page`` (its URL: the page itself and what it asks for) that failed (loading
    failed, or an HTTP status >= 400), with their URLs."""
    failed, urls = [], {}
    for entry in d.get_log("performance"):
        msg = json.loads(entry["message"])["message"]
        if msg.get("method") == "Network.requestWillBeSent" and page in (msg["params"]["request"]["url"],
                                                                         msg["params"].get("documentURL")):
            urls[msg["params"]["requestId"]] = (msg["params"]["request"]["url"][:120], msg["params"].get("documentURL"))
        # Chromium's own requests are not the page's: its start-up navigation (seen as a Document
        # failing with ERR_NAME_NOT_RESOLVED now and then) and its new-tab page's
        # (chrome-untrusted://new-tab-page/..., seen aborted when the first page replaced it)
        if msg.get("method") == "Network.loadingFailed" and msg["params"]["requestId"] in urls:
            failed.append(json.dumps({**msg.get("params"), "url": urls[msg["params"]["requestId"]]}))
        if msg.get("method") == "Network.responseReceived" and msg["params"]["requestId"] in urls and msg["params"]["response"].get("status", 200) >= 400:
            failed.append(json.dumps(msg["params"]["response"].get("url")))
    return failed


def load(d, path: Path) -> str:
    """Open ``path`` from disk, the logs of earlier pages dropped; returns its URL. get() returns at
    the load event as a rule, but now and then at 'interactive' (seen on a busy machine, the large
    inline images still decoding): wait for 'complete', as a reader's browser does."""
    d.get_log("browser")
    d.get_log("performance")
    url = path.resolve().as_uri()
    d.get(url)
    WebDriverWait(d, 60, poll_frequency=0.1).until(lambda d: d.execute_script("return document.readyState") == "complete")
    return url


@pytest.mark.parametrize("kind", KINDS)
def test_report_in_the_browser(driver, kind, tmp_path):
    page = load(driver, fx.report(kind) / "index.html")
    errors = [e for e in driver.get_log("browser") if e["level"] in ("SEVERE", "ERROR", "WARNING")]
    assert not errors, errors
    assert not failed_requests(driver, page)
    sizes = driver.execute_script("return [...document.images].map(i => [i.complete, i.naturalWidth, i.naturalHeight]);")
    assert sizes and all(ok and w > 0 and h > 0 for ok, w, h in sizes), sizes
    driver.save_screenshot(str(tmp_path / f"report_{kind}.png"))
    if kind not in ANIMATED:
        assert driver.execute_script("return document.getElementsByTagName('canvas').length") == 0
        if os.environ.get("WHEELCHAIR_REPORT_SCREENSHOTS") == "1":
            shutil.copy(tmp_path / f"report_{kind}.png", DOCS / f"report_{kind}.png")
        return

    at_start = canvas(driver)
    driver.find_element("id", "anim-play").click()
    assert changes(driver, at_start), "the canvas did not change after a click on play"
    first = canvas(driver)                            # two drawings while playing: they differ too
    assert changes(driver, first), "the canvas did not change while playing"
    driver.find_element("id", "anim-play").click()   # pause
    assert driver.find_element("id", "anim-play").text == "Play"

    n = int(driver.execute_script("return +document.getElementById('anim-scrub').max"))
    driver.execute_script("""const s=document.getElementById('anim-scrub');s.value=0;
        s.dispatchEvent(new Event('input'));""")
    zero = canvas(driver)
    assert zero == at_start                           # the scrubber at 0 draws the first frame again
    driver.execute_script(f"""const s=document.getElementById('anim-scrub');s.value={n // 2};
        s.dispatchEvent(new Event('input'));""")
    middle = canvas(driver)
    assert middle != zero, "moving the scrubber did not redraw the arm"
    data = json.loads(driver.execute_script("return document.getElementById('anim-data').textContent"))
    moved = max(abs(a - b) for a, b in zip(data["el"][0] + data["wr"][0], data["el"][n // 2] + data["wr"][n // 2]))
    assert moved > 0.01, "the arm at mid-scrub is where it was at the start"     # > 1 cm: a visible move
    shot = tmp_path / f"report_{kind}_mid.png"
    driver.find_element("id", "anim").screenshot(str(shot))
    assert shot.stat().st_size > 1000
    if os.environ.get("WHEELCHAIR_REPORT_SCREENSHOTS") == "1":
        driver.execute_script("window.scrollTo(0, 0)")
        shutil.copy(tmp_path / f"report_{kind}.png", DOCS / f"report_{kind}.png")


def test_the_request_check_sees_a_page_asking_for_a_missing_file(driver, tmp_path):
    """The check above is not vacuous: a page whose image is missing is caught, with the file named."""
    page = tmp_path / "missing.html"
    page.write_text('<!doctype html><html><body><img src="nowhere.png"></body></html>')
    failed = failed_requests(driver, load(driver, page))
    assert failed and "nowhere.png" in failed[0], failed
