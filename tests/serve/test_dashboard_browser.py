"""The operator dashboard of ``signalsight serve`` in a real browser.

Starts ``signalsight serve --demo`` (a SUMO junction with four rendered cameras) on a free port
and drives Debian's Chromium headless through Selenium: the four camera pictures load and move
on, the signal stage shown changes, and the page logs no errors. The screenshot it takes is the
README's picture: ``SIGNALSIGHT_SCREENSHOT=docs/img/dashboard.png pytest -q
tests/serve/test_dashboard_browser.py`` copies it there.

Only the system Chromium and chromedriver are used (the driver's path is given, so Selenium
Manager never runs and nothing is downloaded); the test is skipped where they are missing.
"""

from __future__ import annotations

import os
import re
import shutil
import socket
import subprocess
import sys
import time
import urllib.error
import urllib.request
from pathlib import Path
from typing import Any

import pytest

CHROMIUM = Path("/usr/bin/chromium")
CHROMEDRIVER = Path("/usr/bin/chromedriver")
CHROMIUM_ARGS = (
    "--headless=new",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
    "--disable-quic",
    "--window-size=1400,1000",
)
CAMERAS = 4
SERVER_START_S = 60.0
IMAGES_LOAD_S = 30.0
FRAMES_CHANGE_S = 10.0
STAGE_CHANGE_S = 60.0
INTERVAL_S = 40.0  # the demo stores counts every 60 s of control time: 15 s at --speed 4
PICTURE_PLAN_S = 45.0  # the demo's first plan comes about 150 s of control time in
STAGE_RE = re.compile(r"stage\s+(\d+)\s*·\s*(green|amber|all[ _]red)", re.IGNORECASE)


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _tail(path: Path, chars: int = 4000) -> str:
    try:
        return path.read_text(errors="replace")[-chars:]
    except OSError:
        return ""


def _wait_for_server(proc: subprocess.Popen[bytes], url: str, stderr: Path) -> None:
    deadline = time.monotonic() + SERVER_START_S
    last = "no answer"
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            pytest.fail(
                f"signalsight serve exited with status {proc.returncode} before answering "
                f"{url}; its stderr:\n{_tail(stderr)}"
            )
        try:
            with urllib.request.urlopen(url, timeout=2) as r:
                if r.status == 200:
                    return
                last = f"HTTP {r.status}"
        except urllib.error.HTTPError as e:
            last = f"HTTP {e.code}"
        except (urllib.error.URLError, OSError) as e:
            last = str(e)
        time.sleep(0.3)
    pytest.fail(
        f"signalsight serve did not answer {url} within {SERVER_START_S:.0f} s ({last}); "
        f"its stderr:\n{_tail(stderr)}"
    )


def _stop(proc: subprocess.Popen[bytes]) -> None:
    if proc.poll() is not None:
        return
    proc.terminate()
    try:
        proc.wait(timeout=10)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait(timeout=10)


def _chromium(profile: Path, log: Path) -> Any:
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    options = webdriver.ChromeOptions()
    options.binary_location = str(CHROMIUM)
    for arg in CHROMIUM_ARGS:
        options.add_argument(arg)
    options.add_argument(f"--user-data-dir={profile}")
    options.set_capability("goog:loggingPrefs", {"browser": "ALL"})
    # the explicit driver path keeps Selenium Manager (which downloads drivers) from running
    service = Service(executable_path=str(CHROMEDRIVER), log_output=str(log))
    return webdriver.Chrome(service=service, options=options)


def _cameras(driver: Any) -> list[dict[str, Any]]:
    return driver.execute_script(
        "return Array.from(document.querySelectorAll('#cameras img.camera')).map(i => ({"
        "name: i.dataset.camera, src: i.getAttribute('src') || '', frame: i.dataset.frame || '',"
        "width: i.naturalWidth, complete: i.complete}));"
    )


def _stage(driver: Any) -> tuple[str, str] | None:
    from selenium.webdriver.common.by import By

    m = STAGE_RE.search(driver.find_element(By.ID, "stage").text)
    return (m.group(1), m.group(2).lower().replace(" ", "_")) if m else None


def _wait(what: str, timeout: float, check: Any, describe: Any) -> Any:
    deadline = time.monotonic() + timeout
    while True:
        value = check()
        if value:
            return value
        if time.monotonic() > deadline:
            pytest.fail(f"{what} within {timeout:.0f} s; {describe()}")
        time.sleep(0.25)


def check_dashboard(driver: Any, base_url: str, screenshot: Path, picture: bool = False) -> None:
    """The dashboard at ``base_url`` shows moving cameras and a changing signal, without errors."""
    from selenium.webdriver.common.by import By

    driver.get(base_url + "/")
    for element in ("stage", "timeline", "cameras", "lanes", "events", "controller", "sim-time"):
        assert driver.find_elements(By.ID, element), f"the page has no element id={element!r}"

    # (a) four camera pictures load, then each moves on to other frames
    def loaded() -> list[dict[str, Any]] | None:
        cams = _cameras(driver)
        ok = len(cams) == CAMERAS and all(c["complete"] and c["width"] > 0 for c in cams)
        return cams if ok else None

    first = _wait(
        f"{CAMERAS} camera images did not load", IMAGES_LOAD_S, loaded, lambda: _cameras(driver)
    )
    seen = {c["name"]: {(c["src"], c["frame"])} for c in first}

    def moved() -> bool:
        for c in _cameras(driver):
            if c["width"] > 0:
                seen.setdefault(c["name"], set()).add((c["src"], c["frame"]))
        return len(seen) == CAMERAS and all(len(v) >= 3 for v in seen.values())

    _wait(
        "the camera images did not change (3 different frames each)",
        FRAMES_CHANGE_S,
        moved,
        lambda: {k: sorted(f for _, f in v) for k, v in seen.items()},
    )

    # (b) the signal stage shown changes (a green ends: amber, all-red or another stage)
    start = _wait(
        "#stage shows no 'stage N · interval'",
        10,
        lambda: _stage(driver),
        lambda: driver.find_element(By.ID, "stage").text,
    )
    _wait(
        f"the signal shown stayed at stage {start[0]} {start[1]}",
        STAGE_CHANGE_S,
        lambda: (s := _stage(driver)) is not None and s != start,
        lambda: driver.find_element(By.ID, "stage").text,
    )
    assert driver.find_element(By.ID, "sim-time").text.strip() not in ("", "–")
    assert driver.find_element(By.ID, "controller").text.strip() not in ("", "–")

    # (d) the lanes table fills in: a count per lane, then the first stored interval's counts
    def lanes() -> list[list[str]]:
        return driver.execute_script(
            "return Array.from(document.querySelectorAll('#lanes tbody tr'))"
            ".map(r => Array.from(r.cells).map(c => c.textContent.trim()));"
        )

    _wait(
        "the lanes table shows no count since the start",
        10,
        lambda: (rows := lanes()) and all(r[1].isdigit() for r in rows),
        lanes,
    )
    _wait(
        "the lanes table shows no completed interval",
        INTERVAL_S,
        lambda: (rows := lanes()) and all(r[3].isdigit() for r in rows),
        lanes,
    )
    if picture:  # the README's picture: wait for the first plan in the events
        deadline = time.monotonic() + PICTURE_PLAN_S
        while time.monotonic() < deadline and not driver.find_elements(
            By.CSS_SELECTOR, "#events li.plan"
        ):
            time.sleep(0.5)
    time.sleep(2.5)  # one timeline refresh more
    driver.save_screenshot(str(screenshot))

    # (c) nothing went wrong in the page
    try:
        logs = driver.get_log("browser")
    except Exception:  # a driver without the log endpoint
        logs = []
    severe = [e for e in logs if e.get("level") == "SEVERE"]
    assert not severe, "the browser logged errors:\n" + "\n".join(
        f"{e.get('source', '')}: {e.get('message', '')}" for e in severe
    )


@pytest.mark.slow
@pytest.mark.sumo
def test_dashboard_in_chromium(tmp_path: Path) -> None:
    pytest.importorskip("selenium", reason="selenium is not installed")
    for exe in (CHROMIUM, CHROMEDRIVER):
        if not exe.is_file():
            pytest.skip(f"{exe} is missing (apt-get install chromium chromium-driver)")

    port = _free_port()
    base_url = f"http://127.0.0.1:{port}"
    stdout, stderr = tmp_path / "serve.out", tmp_path / "serve.err"
    cmd = [
        sys.executable,
        "-m",
        "signalsight",
        "serve",
        "--demo",
        "--speed",
        "4",
        "--port",
        str(port),
        "--db",
        str(tmp_path / "live.db"),
    ]
    screenshot = tmp_path / "dashboard.png"
    target = os.environ.get("SIGNALSIGHT_SCREENSHOT")
    driver = None
    with stdout.open("wb") as out, stderr.open("wb") as err:
        proc = subprocess.Popen(cmd, stdout=out, stderr=err, stdin=subprocess.DEVNULL)
        try:
            _wait_for_server(proc, base_url + "/api/v1/state", stderr)
            driver = _chromium(tmp_path / "chromium-profile", tmp_path / "chromedriver.log")
            check_dashboard(driver, base_url, screenshot, picture=bool(target))
        finally:
            if driver is not None:
                driver.quit()
            _stop(proc)

    assert screenshot.stat().st_size > 0
    if target:
        Path(target).parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(screenshot, target)
