"""semkp.annotate in a real browser: headless Debian Chromium driven by playwright.

The page opens on copies of the tiny synthetic scans with the session's tiny model,
accepts the model's keypoints, places one by clicking where a known cloud point is
drawn, drags it, undoes and redoes, saves, and the CSV read back holds that point; a
conflicting edit on disk and a save of unplaced keypoints show their messages on the
page. A 20000-point synthetic scan measures the load time (reported, not asserted).
The page opens the first scan of the queue by itself, names the open scan in its URL
(#scan=NAME), follows back and forward and opens that scan again on a reload; the
shape decoder's energy (the plausibility) sorts the list and shows in it.

`make test-ui` runs it (marker `ui`, not part of `make test`). It needs /usr/bin/chromium
(Debian's `chromium`) and the `ui` extra (playwright, which never downloads a browser
here: it launches that executable). SEMKP_SCREENSHOT=docs/annotate.png also writes the
docs/annotate.md's screenshot there.
"""
from __future__ import annotations

import os
import shutil
import tempfile
from pathlib import Path

import numpy as np
import pytest

from semkp import io
from semkp.annotate.folder import ScanFolder
from semkp.annotate.predictions import ModelPredictions
from semkp.scan import CATTLE
from test_annotate_api import make_root, serving
from test_predict import make_tiny_checkpoint  # noqa: F401  (the shared session checkpoint)

pytestmark = pytest.mark.ui

CHROMIUM = "/usr/bin/chromium"
# No outside network here: without these Chromium keeps trying to reach Google's services.
FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
         "--disable-background-networking", "--disable-component-update", "--disable-sync"]
VIEWPORT = {"width": 1360, "height": 760}
PICK_RADIUS, FRONT_BAND = 8, 0.03  # as static/viewer.js picks
TIMEOUT_MS = 60_000


def _need_browser():
    """Skip where the browser is not installed, except in CI (CI must run this)."""
    missing = None
    try:
        import playwright.sync_api  # noqa: F401
    except ImportError:
        missing = "playwright is not installed (pip install -e '.[ui]')"
    if not Path(CHROMIUM).is_file():
        missing = f"{CHROMIUM} is missing (apt-get install chromium)"
    if missing and os.environ.get("CI"):
        pytest.fail(missing)
    if missing:
        pytest.skip(missing)


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    return make_tiny_checkpoint(tmp_path_factory)


@pytest.fixture(scope="module")
def big_scan(tmp_path_factory) -> Path:
    """A 20000-point synthetic scan (default preset, one animal): clouds/ + annotations/."""
    from semkp.synthetic import generate_cohort, load_preset
    base = tmp_path_factory.mktemp("big")
    return generate_cohort(load_preset("default"), base, "big", 1, preprocess=False,
                           progress=False)


@pytest.fixture
def page_on(tiny, big_scan, tmp_path):
    """(page, root, folder): the app on make_root's folder plus the big scan, with the
    tiny model, open in headless Chromium."""
    _need_browser()
    from playwright.sync_api import sync_playwright
    root = make_root(tiny, tmp_path / "root")
    for sub in (io.CLOUDS, io.ANNOTATIONS):
        for f in (big_scan / sub).iterdir():
            shutil.copy(f, root / sub / f.name)
    from semkp.inference import load_model
    folder = ScanFolder(root, CATTLE, ModelPredictions(load_model(tiny["ckpt"]), root / io.CLOUDS,
                                                      method="refined", radius=0.03, seed=0))
    errors: list[str] = []
    with serving(folder) as base, sync_playwright() as pw, \
            tempfile.TemporaryDirectory() as profile:
        ctx = pw.chromium.launch_persistent_context(
            profile, executable_path=CHROMIUM, headless=True, args=FLAGS, viewport=VIEWPORT)
        try:
            page = ctx.new_page()
            page.set_default_timeout(TIMEOUT_MS)
            page.on("pageerror", lambda e: errors.append(str(e)))
            page.goto(base + "/")
            page.wait_for_function("window.annotate && window.annotate.ready === true")
            yield page, root, folder
        finally:
            ctx.close()
    assert not errors, errors  # no uncaught error in the page's scripts


def open_scan(page, name: str, prediction: bool = True) -> None:
    page.click(f"tr[data-name='{name}']")
    page.wait_for_function(f"window.annotate.loadMs[{name!r}] !== undefined")
    if prediction:
        page.wait_for_function(f"window.annotate.scan.name === {name!r} && "
                               "window.annotate.scan.prediction !== null")


def state(page) -> list:
    return page.evaluate("window.annotate.history.state()")


def settle(page) -> None:
    """Wait until the view has drawn what was last asked of it."""
    page.evaluate("new Promise((done) => window.annotate.viewer.onNextRender(done))")


def visible_point(page, away_from: list, avoid_px: float = 24.0, not_near=None,
                  min_px: float = 0.0) -> int:
    """A cloud point drawn in front of its neighbours (no point within PICK_RADIUS px of
    it is more than FRONT_BAND nearer the camera), at least `avoid_px` from the markers
    at `away_from` (a press there would drag them) and `min_px` from point `not_near`;
    the one nearest the centre of the view."""
    s = page.evaluate("window.annotate.viewer.projectAll()")
    x, y, d = (np.asarray(s[k]) for k in ("x", "y", "depth"))
    cx, cy = x.mean(), y.mean()
    marks = np.array([[p["x"], p["y"]] for p in away_from]).reshape(-1, 2)
    for i in np.argsort(np.hypot(x - cx, y - cy)):
        if marks.size and np.hypot(*(marks - [x[i], y[i]]).T).min() < avoid_px:
            continue
        if not_near is not None and np.hypot(x[i] - x[not_near], y[i] - y[not_near]) < min_px:
            continue
        near = np.hypot(x - x[i], y - y[i]) <= PICK_RADIUS
        if d[near].min() >= d[i] - FRONT_BAND:
            return int(i)
    raise AssertionError("no visible point found")


def placed_markers(page) -> list:
    """Client positions of the placed keypoints' markers."""
    return page.evaluate("""() => { const a = window.annotate, v = a.viewer;
        const r = v.canvas.getBoundingClientRect();
        return a.history.state().filter((p) => p).map((p) => {
            const s = v.project(p[0], p[1], p[2]);
            return {x: r.left + s.x, y: r.top + s.y}; }); }""")


def client_of(page, i: int) -> tuple[float, float]:
    s = page.evaluate(f"""() => {{ const v = window.annotate.viewer, P = v.points;
        const r = v.canvas.getBoundingClientRect();
        const s = v.project(P[{3 * i}], P[{3 * i + 1}], P[{3 * i + 2}]);
        return [r.left + s.x, r.top + s.y]; }}""")
    return s[0], s[1]


def open_name(page) -> str:
    return page.evaluate("window.annotate.scan.name")


def list_names(page) -> list[str]:
    return page.eval_on_selector_all("tr[data-name]", "(trs) => trs.map((t) => t.dataset.name)")


def wait_ready(page) -> None:
    """Until the page has its list and has opened its first scan."""
    page.wait_for_function("window.annotate && window.annotate.ready === true")


def load(page, url: str) -> None:
    """A fresh load of `url` (from a blank page: going from one fragment to another of
    the same page is no new load)."""
    page.goto("about:blank")
    page.goto(url)
    wait_ready(page)


def wait_predicted(page) -> None:
    page.wait_for_function("window.annotate.rows.length > 0 && "
                           "document.querySelector('#pending').textContent === ''")


def test_the_url_names_the_open_scan_and_a_reload_opens_it(page_on):
    page, root, folder = page_on
    base = page.url.split("#", 1)[0]
    # opened with no scan named: the first of the list is open, and the URL names it
    assert page.evaluate("window.annotate.scan !== null")
    assert page.url == f"{base}#scan={open_name(page)}"
    # once the model has predicted every scan, a fresh load opens the first of the
    # review queue (least confident first), as the server orders it
    wait_predicted(page)
    load(page, base)
    queue = [r["name"] for r in folder.listing("doubt")["scans"]]
    assert page.input_value("#sort") == "doubt" and list_names(page) == queue
    assert open_name(page) == queue[0] and page.url == f"{base}#scan={queue[0]}"

    # opening another scan names it in the URL; back and forward follow the URL
    other = queue[3]
    open_scan(page, other)
    assert page.url == f"{base}#scan={other}"
    page.go_back()
    page.wait_for_function(f"window.annotate.scan.name === {queue[0]!r}")
    assert page.url == f"{base}#scan={queue[0]}"
    page.go_forward()
    page.wait_for_function(f"window.annotate.scan.name === {other!r}")
    # a reload opens the scan the URL names
    page.reload()
    wait_ready(page)
    assert open_name(page) == other and page.url == f"{base}#scan={other}"

    # a name not in the folder opens the first of the queue (and the URL says so)
    shutil.copy(root / io.CLOUDS / "test_0001.ply", root / io.CLOUDS / "cow+1.ply")
    load(page, f"{base}#scan=nosuch")
    first = list_names(page)[0]
    assert open_name(page) == first and page.url == f"{base}#scan={first}"
    # names are URL-encoded
    open_scan(page, "cow+1")
    assert page.url == f"{base}#scan=cow%2B1"
    load(page, f"{base}#scan=cow%2B1")
    assert open_name(page) == "cow+1"


def test_the_plausibility_sorts_the_list_and_shows_in_it(page_on):
    page, root, folder = page_on
    wait_predicted(page)
    page.select_option("#sort", "plausibility")
    order = folder.listing("plausibility")["scans"]
    page.wait_for_function("document.querySelector('tr[data-name]').dataset.name === "
                           f"{order[0]['name']!r}")
    assert list_names(page) == [r["name"] for r in order]
    energy = [r["plausibility"] for r in order if r["plausibility"] is not None]
    assert energy == sorted(energy, reverse=True) and len(energy) == 7  # all but broken_ply
    assert page.is_visible("#scan-table td.plaus")  # the tiny model carries a shape model
    shown = page.inner_text(f"tr[data-name='{order[0]['name']}'] td.plaus")
    assert float(shown) == pytest.approx(energy[0], rel=0.5)  # compact: 2 or 3 digits
    open_scan(page, order[0]["name"])
    page.wait_for_function("document.querySelector('#shape-note').textContent"
                           f".startsWith('plausibility {shown} (shape')")


def test_annotate_a_scan_in_chromium(page_on, capsys):
    page, root, folder = page_on
    name, m = "test_0002", CATTLE.m
    points = io.read_ply(root / io.CLOUDS / f"{name}.ply")["points"]
    as_f64 = lambda i: [float(v) for v in points[i]]  # the page sends the float32 values

    # the list: every scan, the broken one with its reason, least confident first
    assert page.locator("tr[data-name]").count() == 8
    reasons = page.locator("tr.error-line").all_inner_texts()
    assert sorted(r.split(": ", 1)[1] for r in reasons) == [
        "PLY header has no end_header", "row 2 has 2 values, expected 3 (x,y,z)"]

    open_scan(page, name)
    pred = page.evaluate("window.annotate.scan.prediction.keypoints")
    assert state(page) == [None] * m and len(pred) == m

    page.keyboard.press("a")                                # accept the model's keypoints
    assert state(page) == pred
    page.keyboard.press("t")                                # top view
    settle(page)

    # place keypoint 3 (hip) by clicking where a known point is drawn
    page.keyboard.press("3")
    i = visible_point(page, placed_markers(page))
    page.mouse.click(*client_of(page, i))
    assert state(page)[2] == as_f64(i)
    others_now = [p for j, p in enumerate(state(page)) if j != 2]
    assert others_now == [p for j, p in enumerate(pred) if j != 2]

    # drag it to another visible point, then undo and redo the drag
    others = [p for j, p in enumerate(placed_markers(page)) if j != 2]
    k = visible_point(page, others, not_near=i, min_px=60)
    page.mouse.move(*client_of(page, i))
    page.mouse.down()
    page.mouse.move(*client_of(page, k), steps=8)
    page.mouse.up()
    assert state(page)[2] == as_f64(k)
    page.keyboard.press("Control+z")
    assert state(page)[2] == as_f64(i)
    page.keyboard.press("Control+Shift+Z")
    assert state(page)[2] == as_f64(k)

    # save: the CSV holds the dragged point and the model's other keypoints
    page.click("#save")
    page.wait_for_function("document.querySelector('#message').className === 'ok'")
    assert page.inner_text("#message") == f"saved annotations/{name}.csv"
    csv = root / io.ANNOTATIONS / f"{name}.csv"
    saved = io.read_annotations(csv, m)
    np.testing.assert_array_equal(saved[2], points[k])
    np.testing.assert_array_equal(np.delete(saved, 2, axis=0), np.delete(np.array(pred), 2, axis=0))
    page.wait_for_function(f"document.querySelector(\"tr[data-name='{name}'] td.state\")"
                           ".textContent.startsWith('annotated')")

    # someone else edits the file; the page's next save is refused, then forced
    theirs = "0.5,0.5,0.5\n" * m
    csv.write_text(theirs)
    page.keyboard.press("3")
    page.mouse.click(*client_of(page, i))
    page.click("#save")
    page.wait_for_function(
        "document.querySelector('#message').textContent.includes('changed on disk')")
    assert page.inner_text("#message").endswith("Press save again to overwrite.")
    assert csv.read_text() == theirs
    page.click("#save")
    page.wait_for_function("document.querySelector('#message').className === 'ok'")
    np.testing.assert_array_equal(io.read_annotations(csv, m)[2], points[i])

    # a save with keypoints not placed is refused with the server's message on the page
    open_scan(page, "test_0003")
    page.click("#save")
    page.wait_for_function("document.querySelector('#message').className === 'error'")
    assert page.inner_text("#message") == (f"{root / io.ANNOTATIONS / 'test_0003.csv'}: "
                                           f"keypoint 1 is not placed; place all {m} before saving")
    assert not (root / io.ANNOTATIONS / "test_0003.csv").exists()

    # a 20000-point scan: time from the click to the cloud drawn (reported, not asserted)
    big = "big_0000"
    open_scan(page, big, prediction=False)
    first = page.evaluate(f"performance.getEntriesByName('scan-load:{big}')[0].duration")
    open_scan(page, "test_0001", prediction=False)
    open_scan(page, big)
    again = page.evaluate(f"performance.getEntriesByName('scan-load:{big}')[1].duration")
    n_big = page.evaluate("window.annotate.scan.cloud.n")
    assert n_big == 20000
    with capsys.disabled():
        print(f"\n[annotate] {n_big}-point scan drawn in {first:.0f} ms (first open), "
              f"{again:.0f} ms (again)")

    # C cycles the colourings (heat: the model's, of the chosen keypoint)
    modes = []
    for _ in range(3):
        page.keyboard.press("c")
        modes.append(page.evaluate("window.annotate.colour"))
    assert modes == ["height", "heat", "camera"]

    # docs/annotate.md's picture: the big scan, its annotation, the list with confidences
    page.uncheck("#show-predicted")
    page.keyboard.press("2")
    assert page.evaluate("window.annotate.chosen") == 1
    settle(page)
    shot = Path(os.environ.get("SEMKP_SCREENSHOT") or root / "annotate.png")
    shot.parent.mkdir(parents=True, exist_ok=True)
    page.screenshot(path=str(shot))
    assert shot.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
