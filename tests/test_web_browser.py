"""The console's page in a real headless browser (issue 15): Debian's chromium, driven by Selenium
through Debian's chromedriver (an explicit Service: Selenium Manager downloads nothing).

One `gazed --dry-run --loop --web 0.0.0.0:PORT --record F` daemon on the shipped demo
scene and one browser for the module. The console listens beyond loopback here, so the
page's stream must send its token too (and `/api/state` wants it). The page is opened with
the printed address (the token in its fragment); it shows the camera with the faces boxed
and their scores changing; a click on a face turns the head there (checked in the record);
pause and resume; and a screenshot (`GAZED_CONSOLE_SCREENSHOT=docs/console.png` keeps it for
the README).
"""

from __future__ import annotations

import json
import os
import shutil
import struct
from pathlib import Path

import pytest

from helpers import console_address, free_port, http, read_jsonl, start_gazed, wait_until, write_toml

pytestmark = pytest.mark.slow

CHROMIUM, CHROMEDRIVER = "/usr/bin/chromium", "/usr/bin/chromedriver"


def _browser():
    missing = [p for p in (CHROMIUM, CHROMEDRIVER) if not Path(p).exists()]
    assert not missing, (f"{', '.join(missing)} missing: apt-get install -y --no-install-recommends "
                         "chromium chromium-driver (.ci/run does)")
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    opts = webdriver.ChromeOptions()
    opts.binary_location = CHROMIUM
    for arg in ("--headless=new", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage",
                "--window-size=1400,1000", "--hide-scrollbars"):
        opts.add_argument(arg)
    return webdriver.Chrome(service=Service(executable_path=CHROMEDRIVER), options=opts)


@pytest.fixture(scope="module")
def page(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("web_browser")
    port = free_port()
    cfg = write_toml(tmp / "config.toml", {"attention": {"seed": 0},
                                           "health": {"socket": str(tmp / "gazed.sock"), "status_interval_s": 0.5}})
    proc = start_gazed(["--config", str(cfg), "--dry-run", "--loop", "--web", f"0.0.0.0:{port}",
                        "--record", "run.jsonl"], tmp)
    driver = None
    try:
        _, token = console_address(tmp, proc)
        url = f"http://127.0.0.1:{port}/"
        driver = _browser()
        driver.get(f"{url}#token={token}")
        yield {"driver": driver, "proc": proc, "tmp": tmp, "url": url, "token": token}
    finally:
        if driver is not None:
            driver.quit()
        if proc.poll() is None:
            proc.terminate()
            proc.wait(timeout=60)


def js(page, expr: str):
    return page["driver"].execute_script(f"return {expr};")


def test_not_on_loopback_reads_need_the_token_too(page):
    assert http("GET", page["url"] + "api/state")[0] == 401
    assert http("GET", page["url"] + "api/state", headers={"Authorization": "Bearer nope"})[0] == 401
    status, s = http("GET", page["url"] + "api/state", headers={"Authorization": f"Bearer {page['token']}"})
    assert status == 200 and "faces" in s


def test_not_on_loopback_the_stream_wants_the_token_first(page):
    import asyncio

    import aiohttp

    async def first(token: str | None):
        async with aiohttp.ClientSession() as session:
            async with session.ws_connect(page["url"].replace("http://", "ws://") + "api/stream") as ws:
                if token is not None:
                    await ws.send_str(json.dumps({"token": token}))
                msg = await ws.receive(timeout=30)
                return msg.type, ws.close_code

    for token in ("wrong", ""):
        kind, code = asyncio.run(first(token))
        assert kind in (aiohttp.WSMsgType.CLOSE, aiohttp.WSMsgType.CLOSED, aiohttp.WSMsgType.CLOSING) and code == 4401
    kind, _ = asyncio.run(first(page["token"]))
    assert kind == aiohttp.WSMsgType.TEXT                       # the state comes first


def test_the_token_leaves_the_address_for_session_storage(page):
    wait_until(lambda: js(page, "window.gazed && window.gazed.connected"), what="the page's stream to connect")
    assert "token" not in page["driver"].current_url
    assert js(page, "sessionStorage.getItem('gazed-token')") == page["token"]


def test_the_camera_shows_the_faces_boxed_and_their_scores_change(page):
    wait_until(lambda: js(page, "window.gazed.framesShown") >= 10 and js(page, "window.gazed.boxesDrawn") >= 2,
               what="frames drawn with the faces boxed")
    size = js(page, "[document.getElementById('camera').width, document.getElementById('camera').height]")
    assert size[0] >= 320 and size[1] >= 240
    # the camera canvas is not blank: the demo's picture is drawn on it
    lit = js(page, "(() => { const c = document.getElementById('camera'), d = c.getContext('2d')"
                   ".getImageData(0, 0, c.width, c.height).data; let n = 0; for (let i = 0; i < d.length; i += 400)"
                   " n += d[i] + d[i+1] + d[i+2] > 60; return n; })()")
    assert lit > 100
    seen: set[tuple] = set()

    def changed():
        rows = js(page, "[...document.querySelectorAll('#faces tbody tr')].map((r) => r.textContent)")
        seen.add(tuple(rows))
        return len(rows) >= 2 and len(seen) >= 3

    wait_until(changed, what="the faces' scores changing on the page")
    s = js(page, "window.gazed.state")
    # one box and one row per person (their current track), each box where the frame shown has it
    current = {f["id"]: f for f in s["faces"] if f.get("current", True)}
    drawn, here = js(page, "[window.gazed.drawn, window.gazed.frameBoxes]")    # (one frame's, read at once)
    assert drawn and {b["id"] for b in drawn} <= set(current)
    assert all(b["box"] == pytest.approx(here[str(b["id"])], abs=0.11) for b in drawn if str(b["id"]) in here)
    assert all(r.startswith(("person", "-")) for r in
               js(page, "[...document.querySelectorAll('#faces tbody tr')].map((r) => r.textContent)"))
    assert all(f["probability"] is None or 0.0 <= f["probability"] <= 1.0 for f in s["faces"])
    assert js(page, "document.getElementById('health').textContent").count("scoring") == 1
    assert js(page, "window.gazed.state.display_latency_ms.n") > 0     # the page answers each drawn frame


def test_click_a_face_and_the_head_goes_there_pause_and_resume(page, tmp_path):
    from selenium.webdriver import ActionChains

    d = page["driver"]
    record = page["tmp"] / "run.jsonl"
    d.find_element("id", "pause").click()
    wait_until(lambda: js(page, "window.gazed.state.controls.paused") is True, what="the page to show 'paused'")
    # the face farthest from where the head points now, so the move is a real one; read once the head is
    # still and its faces come from a picture taken after it stopped (a move under way when the operator
    # paused runs to its end, and a loaded machine shows boxes from where the head was)

    def still(st):
        mv = st.get("move")
        return (st.get("faces_t") is not None and len(st["faces"]) >= 2
                and (mv is None or (not mv["active"] and st["faces_t"] > mv["ended_t"])))

    s = wait_until(lambda: (st := js(page, "window.gazed.state")) and still(st) and st,
                   what="faces on the page from a picture taken with the head still")
    cam = d.find_element("id", "camera")
    w, h = s["camera"]["size"]
    # where the picture points: the head's direction for a camera on the head, straight ahead for one on a stand
    facing = s["head"][0] if s["camera"]["mount"] == "head" else 0.0

    def yaw_of(f):      # a face's direction (yaw positive = left, so right of the centre is negative)
        return facing - ((f["box"][0] + f["box"][2]) / 2 - w / 2) / w * s["camera"]["hfov_deg"]

    def off(f):
        return abs(yaw_of(f) - s["head"][0])

    face = max(s["faces"], key=off)
    cx, cy = (face["box"][0] + face["box"][2]) / 2, (face["box"][1] + face["box"][3]) / 2
    rect = cam.rect
    ActionChains(d).move_to_element_with_offset(cam, int(cx / w * rect["width"] - rect["width"] / 2),
                                                int(cy / h * rect["height"] - rect["height"] / 2)).click().perform()

    def arrived():
        recs = read_jsonl(record)
        looks = [r for r in recs if r["type"] == "operator" and r["action"] == "look"]
        if not looks:
            return None
        look = looks[-1]
        at = [r for r in recs if r["type"] == "joints" and r["t"] > look["t"]
              and abs(r["yaw"] - look["yaw"]) < 1.5 and abs(r["pitch"] - look["pitch"]) < 1.5]
        return look if at else None

    look = wait_until(arrived, what="the head at the clicked face, in the record")
    # the face clicked (its track id may be newer than `s`'s: the page redraws as faces are scored,
    # and the looped scene starts new tracks), at the direction of the box clicked
    clicked_yaw = yaw_of(face)
    assert look.get("face_id") is not None and abs(look["yaw"] - clicked_yaw) < 10.0, (look, clicked_yaw)
    # paused: the head holds there (no autonomous move starts after the operator's)
    later = wait_until(lambda: (recs := read_jsonl(record)) and recs[-1]["t"] > look["t"] + 2.0 and recs,
                       what="2 s more of the record")
    starts = [r for r in later if r["type"] == "move" and r["event"] == "start" and r["t"] > look["t"]]
    assert len(starts) == 1 and starts[0]["to"] == [look["yaw"], look["pitch"]]
    s = js(page, "window.gazed.state")
    # a person on the map: the head turns to their direction
    person = max(s["people"], key=lambda p: abs(p["yaw"] - look["yaw"]))
    m = d.find_element("id", "map")
    size = js(page, "document.getElementById('map').width")
    import math

    r = (size / 2 - 14) * 0.8
    px, py = -r * math.sin(math.radians(person["yaw"])), -r * math.cos(math.radians(person["yaw"]))
    ActionChains(d).move_to_element_with_offset(m, int(px * m.rect["width"] / size),
                                                int(py * m.rect["height"] / size)).click().perform()
    # the page sends the person's direction as it knows it when clicked: the map refines it as
    # faces are scored, so it may have moved a little since `s` (people are ~27 deg apart here)
    others = [p["yaw"] for p in s["people"] if p is not person]
    wait_until(lambda: [r for r in read_jsonl(record) if r["type"] == "operator" and r["action"] == "look"
                        and "face_id" not in r and abs(r["yaw"] - person["yaw"]) < 3.0
                        and all(abs(r["yaw"] - y) > abs(r["yaw"] - person["yaw"]) for y in others)],
               what="a look at the person clicked on the map")
    d.find_element("id", "resume").click()
    wait_until(lambda: js(page, "window.gazed.state.controls.paused") is False, what="the page to show 'resumed'")
    ops = wait_until(lambda: [r["action"] for r in read_jsonl(record) if r["type"] == "operator"][-1:] == ["resume"]
                     and [r["action"] for r in read_jsonl(record) if r["type"] == "operator"],
                     what="resume in the record")
    assert ops == ["pause", "look", "look", "resume"]
    # the screenshot: once the resumed head has a new move drawn
    wait_until(lambda: js(page, "window.gazed.state.move && window.gazed.state.strip.head.length") > 20,
               what="a strip worth showing")
    shot = tmp_path / "console.png"
    assert d.save_screenshot(str(shot))
    png = shot.read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and struct.unpack(">II", png[16:24]) == (1400, 1000) or len(png) > 50_000
    keep = os.environ.get("GAZED_CONSOLE_SCREENSHOT")
    if keep:
        shutil.copyfile(shot, keep)
