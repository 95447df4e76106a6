"""The demo's pages in a real browser (headless Chromium through selenium and chromedriver).

Marked ``browser``. Asserted on the demo's index and one replay report: every image loaded
(``naturalWidth > 0``), no console errors, no horizontal scroll at 1280 px nor at a phone's
width, the verdict banner is the page's first element, every link resolves to a file; on the
replay report the verdict and the overlay figure are visible without scrolling at 1280x800
(a screenshot is saved), and in print media at an A4 width nothing overflows, no figure
breaks across pages and the folded details print. Skips, saying why, where Chromium or
chromedriver is absent (``.ci/run`` installs Debian's ``chromium`` and ``chromium-driver``).
"""

from __future__ import annotations

import os
import shutil
from pathlib import Path
from urllib.parse import unquote, urlsplit

import pytest

pytestmark = pytest.mark.browser

PHONE_PX = 390
A4_PRINT_PX = 680  # 210 mm less 2 x 1.5 cm margins at 96 px per inch


def _browser_paths() -> tuple[str, str]:
    chrome = next((p for p in map(shutil.which, ("chromium", "chromium-browser",
                                                 "google-chrome")) if p), None)
    driver = shutil.which("chromedriver")
    if chrome is None or driver is None:
        pytest.skip("no browser: Chromium and chromedriver are not installed (apt-get install "
                    "chromium chromium-driver; .ci/run does)")
    return chrome, driver


@pytest.fixture(scope="module")
def browser():
    pytest.importorskip("selenium", reason="selenium is not installed (pip install -e .[test])")
    chrome, driver_path = _browser_paths()
    from selenium import webdriver
    from selenium.webdriver.chrome.options import Options
    from selenium.webdriver.chrome.service import Service

    options = Options()
    options.binary_location = chrome
    for arg in ("--headless=new", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage",
                "--hide-scrollbars", "--window-size=1280,800",
                "--allow-file-access-from-files"):
        options.add_argument(arg)
    options.set_capability("goog:loggingPrefs", {"browser": "ALL"})
    try:
        driver = webdriver.Chrome(service=Service(driver_path), options=options)
    except Exception as exc:  # noqa: BLE001 - a browser that cannot start is a skip, said why
        pytest.skip(f"Chromium did not start: {str(exc).splitlines()[0]}")
    yield driver
    driver.quit()


@pytest.fixture(scope="module")
def demo(demo_run):
    """The demo's folder (run once for the session, conftest)."""
    out, code, _ = demo_run
    assert code == 0
    return out


def _open(driver, path: Path, width: int = 1280, height: int = 800):
    """Open ``path`` with a viewport of ``width`` x ``height`` CSS px (the window's frame added)."""
    driver.set_window_size(width, height)
    inner = driver.execute_script("return [window.innerWidth, window.innerHeight]")
    if inner != [width, height]:
        driver.set_window_size(2 * width - inner[0], 2 * height - inner[1])
    driver.get(path.resolve().as_uri())
    driver.execute_script("return document.readyState")
    # wait for every image (data: URIs and files) to finish loading
    driver.execute_async_script(
        "const done = arguments[arguments.length - 1];"
        "Promise.all(Array.from(document.images).map(i => i.complete ? 0 :"
        " new Promise(r => { i.onload = i.onerror = r; }))).then(() => done(0));")
    viewport = driver.execute_script("return [window.innerWidth, window.innerHeight]")
    assert viewport == [width, height], f"the viewport is {viewport}, not {width} x {height}"


def _no_horizontal_scroll(driver) -> tuple[int, int]:
    return tuple(driver.execute_script(
        "return [document.documentElement.scrollWidth, document.documentElement.clientWidth]"))


def _check_page(driver, path: Path) -> None:
    _open(driver, path)
    driver.get_log("browser")  # noqa: B018 - drop what an earlier page logged
    driver.refresh()
    _open(driver, path)
    broken = driver.execute_script(
        "return Array.from(document.images).filter(i => !(i.complete && i.naturalWidth > 0))"
        ".map(i => i.getAttribute('alt') || i.src.slice(0, 80))")
    assert broken == [], f"{path.name}: images not loaded: {broken}"
    errors = [e for e in driver.get_log("browser") if e["level"] == "SEVERE"]
    assert errors == [], f"{path.name}: console errors: {errors}"
    scroll, client = _no_horizontal_scroll(driver)
    assert scroll <= client, f"{path.name}: {scroll} px of content in {client} px at 1280"
    first = driver.execute_script("const e = document.body.firstElementChild;"
                                  "return [e.id, e.className, e.getBoundingClientRect().top]")
    assert first[0] == "verdict" and "banner" in first[1], f"{path.name} starts with {first}"
    assert first[2] < 40
    hrefs = driver.execute_script("return Array.from(document.links).map(a => a.href)")
    assert hrefs, f"{path.name} has no links"
    for href in hrefs:
        parts = urlsplit(href)
        assert parts.scheme == "file", f"{path.name}: a link out of the folder: {href}"
        target = Path(unquote(parts.path))
        assert target.is_file(), f"{path.name}: the link {href} names no file"
    _open(driver, path, PHONE_PX, 844)
    scroll, client = _no_horizontal_scroll(driver)
    assert scroll <= client, f"{path.name}: {scroll} px of content in {client} px on a phone"
    _check_print(driver, path)


def _check_print(driver, path: Path) -> None:
    """Print media at an A4 page's width: nothing overflows, no figure may break."""
    _open(driver, path, A4_PRINT_PX, 1000)
    driver.execute_cdp_cmd("Emulation.setEmulatedMedia", {"media": "print"})
    try:
        scroll, client = _no_horizontal_scroll(driver)
        assert scroll <= client, f"{path.name}: {scroll} px in {client} px printed on A4"
        loose = driver.execute_script(
            "return Array.from(document.querySelectorAll('figure')).filter(f =>"
            " getComputedStyle(f).breakInside !== 'avoid' ||"
            " f.getBoundingClientRect().width > document.documentElement.clientWidth)"
            ".map(f => f.querySelector('img').alt)")
        assert loose == [], f"{path.name}: figures that could be cut in print: {loose}"
        hidden = driver.execute_script(
            "return Array.from(document.querySelectorAll('details > :not(summary)'))"
            ".filter(e => e.getClientRects().length === 0).length")
        assert hidden == 0, f"{path.name}: {hidden} folded parts would not print"
    finally:
        driver.execute_cdp_cmd("Emulation.setEmulatedMedia", {"media": ""})


def test_demo_index_in_a_browser(browser, demo):
    _check_page(browser, demo / "index.html")
    _open(browser, demo / "index.html")
    rows = browser.execute_script("return document.querySelectorAll('table.index tbody tr')"
                                  ".length")
    assert rows == len(list(demo.glob("*.summary.json"))) - 1  # the calibration is no exercise


def test_replay_report_in_a_browser(browser, demo, tmp_path):
    report = demo / "06_heel_slide_replay" / "report.html"
    _check_page(browser, report)
    _open(browser, report)
    verdict, overlay, height = browser.execute_script(
        "const r = e => e.getBoundingClientRect();"
        "return [r(document.getElementById('verdict')).bottom,"
        " r(document.querySelector('img[alt=overlay]')).bottom, window.innerHeight]")
    assert verdict < overlay <= height, "the overlay figure is not all visible at 1280x800"
    wide = browser.execute_script(
        "document.querySelectorAll('details').forEach(d => { d.open = true; });"
        "return Array.from(document.querySelectorAll('.scroll'))"
        ".filter(b => b.scrollWidth > b.clientWidth)"
        ".map(b => (b.querySelector('caption') || b).textContent.slice(0, 50))")
    assert wide == [], f"tables that scroll sideways at 1280 px, folded ones opened: {wide}"
    shot = Path(os.environ.get("GONIOFLOW_SCREENSHOTS", tmp_path)) / "replay_report_1280.png"
    shot.parent.mkdir(parents=True, exist_ok=True)
    assert browser.save_screenshot(str(shot))
    assert shot.read_bytes()[:4] == b"\x89PNG"


def test_sweep_report_tables_fit_1280_px_and_a_phone(browser, tmp_path):
    """The sweep page (from a synthetic sweep table, with stopped and failed cases): no table
    scrolls sideways at 1280 px, and on a phone the page itself does not."""
    from test_sweep_summary import frame, stop_table

    from gonioflow.studies.report import report_html
    from gonioflow.studies.summary import summarize_sweep

    rows = stop_table().to_dict("records")
    for r in rows:  # the longest of the six exercises' names
        r["exercise"] = "resisted_quadriceps_extension"
    rows[3]["failure"] = "subject out of model range: height 1.70 m below the 1.44 m of Table 1"
    table = frame(rows)
    path = tmp_path / "report.html"
    path.write_text(report_html(summarize_sweep(table, path_tolerance_deg=10.0), table, {},
                                provenance={"inputs": {"table": "sweep.parquet"}}))
    _open(browser, path)
    first = browser.execute_script("return document.body.firstElementChild.id")
    assert first == "verdict"
    wide = browser.execute_script(
        "document.querySelectorAll('details').forEach(d => { d.open = true; });"
        "return Array.from(document.querySelectorAll('.scroll'))"
        ".filter(b => b.scrollWidth > b.clientWidth)"
        ".map(b => b.previousElementSibling.textContent)")
    assert wide == [], f"tables that scroll sideways at 1280 px (after the heading): {wide}"
    cards = browser.execute_script("return document.querySelectorAll('table.cards').length")
    assert cards == 3  # shares, worst cases, stopped and failed: one card per row on a phone
    _open(browser, path, PHONE_PX, 844)
    scroll, client = _no_horizontal_scroll(browser)
    assert scroll <= client, f"{scroll} px of content in {client} px on a phone"
