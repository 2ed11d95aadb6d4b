"""`mjxplan gui` in a real browser: steps 1 to 9 on a tiny config, through headless Chromium.

Debian's `chromium` (installed by .ci/gui-deps.sh) is driven by Playwright's
Python API with `executable_path`, since no browser can be downloaded at run
time. MJXPLAN_GUI_SHOTS=DIR also writes the screenshots of the steps there
(docs/gui_*.png were made so).
"""
from __future__ import annotations

import json
import os
import re
import socket
import subprocess
import sys
import time
import zipfile
from pathlib import Path

import pytest

CHROMIUM = os.environ.get("MJXPLAN_CHROMIUM", "/usr/bin/chromium")
ROOT = Path(__file__).resolve().parents[1]
pytestmark = pytest.mark.slow


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture
def server(tmp_path):
    port, wd, log = _free_port(), tmp_path / "wd", tmp_path / "server.log"
    env = {**os.environ, "PYTHONPATH": str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", "")}
    with open(log, "w") as out:
        proc = subprocess.Popen([sys.executable, "-m", "mjxplan.cli", "gui", "--port", str(port), "--workdir", "wd"],
                                cwd=tmp_path, env=env, stdout=out, stderr=subprocess.STDOUT)
    try:
        deadline = time.monotonic() + 120
        while "mjxplan gui: http" not in log.read_text():
            assert proc.poll() is None, f"the server exited:\n{log.read_text()}"
            assert time.monotonic() < deadline, f"the server did not start:\n{log.read_text()}"
            time.sleep(0.3)
        yield f"http://127.0.0.1:{port}", wd, log
    finally:
        proc.terminate()
        try:
            proc.wait(20)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(5)


def _shot(page, name: str, tmp: Path) -> None:
    folder = os.environ.get("MJXPLAN_GUI_SHOTS")
    path = Path(folder) / f"gui_{name}.png" if folder else tmp / f"gui_{name}.png"
    path.parent.mkdir(parents=True, exist_ok=True)
    page.screenshot(path=str(path))
    if folder:  # small PNGs for the docs: an adaptive palette
        from PIL import Image

        Image.open(path).convert("RGB").quantize(colors=256).save(path, optimize=True)
    assert path.stat().st_size > 5000  # something was drawn


def test_nine_steps_in_chromium(server, tmp_path):
    if not Path(CHROMIUM).is_file():
        pytest.skip(f"Debian's chromium is not installed at {CHROMIUM} (run .ci/gui-deps.sh)")
    from playwright.sync_api import expect, sync_playwright

    url, wd, log = server
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, args=[
            "--no-sandbox", "--use-angle=swiftshader", "--enable-unsafe-swiftshader"])
        try:
            page = browser.new_page(viewport={"width": 1280, "height": 760}, accept_downloads=True)
            page.goto(url)
            expect(page.get_by_role("tab", name="1 Config")).to_be_visible(timeout=60_000)
            _steps(page, wd, tmp_path, log)
        finally:
            browser.close()


def _steps(page, wd: Path, tmp: Path, log: Path) -> None:
    from playwright.sync_api import expect

    body = page.locator("body")

    def tab(name):
        page.get_by_role("tab", name=name).click()

    def click(name):
        page.get_by_role("button", name=name, exact=True).click()

    def field(label):
        # viser's label points at its input only without a hint: find the input in the label's row
        return page.locator(f"xpath=//label[normalize-space(.)='{label}']"
                            "/ancestor::div[contains(@class, 'mantine-Flex-root')][1]//input").first

    def wait_for(text, timeout=60):
        try:
            expect(body).to_contain_text(text, timeout=timeout * 1000)
        except AssertionError:
            shown = body.inner_text()[:1500]
            raise AssertionError(f"page never showed {text!r}; the page:\n{shown}\nserver log:\n"
                                 f"{log.read_text()[-3000:]}") from None

    def commit(label, value):
        field(label).fill(value)
        field(label).press("Tab")  # commit the field: viser sends a value to the server when it settles
        expect(field(label)).to_have_value(value)
        # viser's client sends every input's updates through one 50 ms throttle that keeps only the latest
        # message: a field's value followed within 50 ms by another field's is dropped (CI lost paths_per_env)
        page.wait_for_timeout(300)

    def click_until(name, text, tries=8, first=None):
        # viser throttles its field updates, and a loaded CI machine can deliver the click first: the
        # buttons used here are idempotent (Apply, Set start), so click again until the answer shows
        for i in range(tries - 1):
            click(name)
            try:
                expect(body).to_contain_text(first if (first is not None and i == 0) else text, timeout=5000)
                return
            except AssertionError:
                page.wait_for_timeout(1000)
        click(name)
        wait_for(text, timeout=20)

    # 1. config: a refused value, then the tiny config, saved
    tab("1 Config")
    field("envs").fill("0")
    click("Apply")
    wait_for("'envs': must be at least 1")
    tiny = {"envs": "3", "paths_per_env": "10", "workers": "1", "scene": '{"family": "s2d"}'}
    for key, value in tiny.items():
        commit(key, value)
    page.wait_for_timeout(500)
    # a late answer can be overwritten by the next click's "no change": the fields are applied then,
    # which the saved file below proves
    click_until("Apply", re.compile(r"applied [a-z_, ]*paths_per_env|Config - no change"), first=re.compile(
        r"applied [a-z_, ]*paths_per_env"))
    config, saved = wd / "config.json", {}
    for _ in range(4):  # Save until the file holds every field; a value the server never got is sent again
        config.unlink(missing_ok=True)
        click("Save")
        deadline = time.monotonic() + 10
        while not config.is_file() and time.monotonic() < deadline:
            time.sleep(0.2)
        saved = json.loads(config.read_text()) if config.is_file() else {}
        got = {"envs": str(saved.get("envs")), "paths_per_env": str(saved.get("paths_per_env")),
               "workers": str(saved.get("workers")), "scene": json.dumps({"family": saved.get("scene", {}).get("family")})}
        missing = [k for k in tiny if got[k] != tiny[k]]
        if not missing:
            break
        for key in missing:
            commit(key, "")
            commit(key, tiny[key])
    wait_for("saved")
    assert (saved["envs"], saved["paths_per_env"], saved["scene"]["family"]) == (3, 10, "s2d")
    notice = page.get_by_text("Software WebGL rendering detected")  # swiftshader's notice: cosmetic
    if notice.count():
        notice.locator("xpath=ancestor::div[.//button][1]//button").first.click(timeout=5000)
    page.get_by_role("tab", name="1 Config").scroll_into_view_if_needed()
    _shot(page, "config", tmp)

    # 2. generate and encode (in the background: the page answers meanwhile)
    tab("2 Generate")
    click("Generate")
    tab("1 Config")  # the page is not blocked while the job runs
    tab("2 Generate")
    wait_for("done: 30 paths", timeout=240)
    ds = wd / "dataset"
    manifest = json.loads((ds / "manifest.json").read_text())
    assert manifest["counts"]["paths"] == 30 and (ds.parent / f"{ds.name}_native" / "info.json").is_file()
    expect(page.get_by_role("table").first).to_contain_text("RRTConnect")
    _shot(page, "generate", tmp)

    # 3. load data: the new dataset is the first recent output
    tab("3 Data")
    click("Refresh")
    expect(field("recent")).to_have_value(re.compile(r"wd/dataset$"))
    click("Load")
    wait_for("loaded")

    # 4. the planning space read from the data
    tab("4 Space")
    wait_for("space of dimension 2")

    # 5. train two epochs of a small network
    tab("5 Train")
    commit("epochs", "2")
    commit("settings", "model.enet_layers=[32] model.pnet_layers=[32,16] model.latent=4 batch_size=16")
    page.wait_for_timeout(1500)  # Train is not idempotent: give the throttled updates time to arrive
    click("Train")
    wait_for("done: 2 epochs", timeout=300)
    run = wd / "mpnet"
    assert [r["epoch"] for r in json.loads((run / "loss.json").read_text())["history"]] == [1, 2]
    _shot(page, "train", tmp)

    # 6. an unseen environment in 3D
    tab("6 Env")
    click("Load environment")
    wait_for("obstacles, Rn robot, cloud of")
    page.wait_for_timeout(1500)
    _shot(page, "env", tmp)

    # 7. start and goal: refused out of bounds and in collision, the accepted one stays
    from mjxplan.generation.dataset import Dataset

    tab("7 Query")
    start = field("start").input_value()
    assert len(start.split()) == 2
    commit("start", "100 100")
    click_until("Set start", "is outside the bounds")
    expect(field("start")).to_have_value(start)
    unseen = json.loads((ds.parent / f"{ds.name}_native" / "info.json").read_text())["splits"]["test_unseen"]["envs"][0]
    ob = Dataset.open(ds).env(unseen).scene.active_obstacles[0]
    commit("start", f"{ob.pos[0]} {ob.pos[1]}")
    click_until("Set start", "is in collision")
    expect(field("start")).to_have_value(start)

    # 8. the network, the hybrid planner and the expert on that query
    tab("8 Plan")
    click("Compute all")
    wait_for("RRTConnect: ", timeout=300)
    table = page.get_by_role("table").last
    for name in ("neural", "hybrid", "RRTConnect"):
        expect(table).to_contain_text(name)
    page.wait_for_timeout(1500)
    _shot(page, "plan", tmp)

    # 9. the Kautham taskfile, written and downloaded
    tab("9 Kautham")
    with page.expect_download(timeout=60_000) as dl:
        click("Write taskfile")
    wait_for("and its problem file")
    got = tmp / "task.zip"
    dl.value.save_as(got)
    names = zipfile.ZipFile(got).namelist()
    assert "task.xml" in names and "task_problem.xml" in names
    tasks = list((wd / "taskfiles").glob(f"env{unseen}_*/task.xml"))
    assert tasks and tasks[0].parent.name in (f"env{unseen}_neural", f"env{unseen}_hybrid")  # the network's path
    assert len(tasks) == 1 and (tasks[0].parent / "task_problem.xml").is_file()
    assert "<Conf>" in tasks[0].read_text() or "<Transit>" in tasks[0].read_text()
    _shot(page, "kautham", tmp)
    assert "Traceback" not in log.read_text()
