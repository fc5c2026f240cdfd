"""semkp.annotate's HTTP API without a browser: the list, clouds, predictions, saves,
conflicts, path traversal and bad files, on copies of the tiny synthetic scans and the
session's tiny checkpoint (test_predict.make_tiny_checkpoint; it carries the keypoint
shape model semkp.train fits, and a copy without it stands for an older checkpoint)."""
from __future__ import annotations

import contextlib
import http.client
import json
import os
import shutil
import subprocess
import sys
import time
import urllib.error
import urllib.request
from pathlib import Path

import numpy as np
import pytest
from hydra import compose, initialize_config_dir

from semkp import io
from semkp.annotate.folder import ScanFolder, file_version
from semkp.annotate.jobs import PreprocessJobs, PreprocessSettings
from semkp.annotate.predictions import (FilePredictions, ModelPredictions, quantize_heat,
                                        resolve_checkpoint)
from semkp.annotate.server import AnnotateServer, serve_in_thread
from semkp.cli import CONF_DIR
from semkp.errors import SemkpError
from semkp.inference import load_model
from semkp.inference.predict import predict_path, predict_scan
from semkp.scan import CATTLE
from test_predict import make_tiny_checkpoint  # noqa: F401  (the shared session checkpoint)

REPO = Path(__file__).resolve().parent.parent
M = CATTLE.m
ANNOTATED, UNANNOTATED = ("test_0000", "test_0001"), ("test_0002", "test_0003")
CAMERA_IDS = np.array([0, 9, 16, 1000])  # any non-negative integers


#: ModelPredictions' values, as conf/annotate.yaml gives them
PREDICT_OPTS = {"method": "refined", "radius": 0.03, "seed": 0}


@pytest.fixture(scope="session")
def tiny(tmp_path_factory):
    return make_tiny_checkpoint(tmp_path_factory)


# ----------------------------------------------------------------------------- helpers
def make_root(tiny: dict, dest: Path) -> Path:
    """ROOT in the original layout: 2 annotated and 2 unannotated tiny test scans, one
    broken PLY, one scan with a broken CSV, one with camera ids 0, 9, 16, 1000."""
    src = tiny["root"] / "test"
    (dest / io.CLOUDS).mkdir(parents=True)
    (dest / io.ANNOTATIONS).mkdir()
    for name in ANNOTATED + UNANNOTATED:
        shutil.copy(src / io.CLOUDS / f"{name}.ply", dest / io.CLOUDS)
    for name in ANNOTATED:
        shutil.copy(src / io.ANNOTATIONS / f"{name}.csv", dest / io.ANNOTATIONS)
    (dest / io.CLOUDS / "broken_ply.ply").write_bytes(b"ply\nformat ascii 1.0\nelement vertex 5\n")
    shutil.copy(src / io.CLOUDS / "test_0000.ply", dest / io.CLOUDS / "broken_csv.ply")
    (dest / io.ANNOTATIONS / "broken_csv.csv").write_text("1,2,3\n4,5\n")
    pts = io.read_ply(src / io.CLOUDS / "test_0001.ply")["points"]
    io.write_ply(dest / io.CLOUDS / "cameras.ply", pts, camera=np.resize(CAMERA_IDS, len(pts)))
    return dest


@contextlib.contextmanager
def serving(folder: ScanFolder):
    """The app on a free loopback port; yields its base URL."""
    server = AnnotateServer(folder, "127.0.0.1", 0)
    serve_in_thread(server)
    try:
        yield server.url.rstrip("/")
    finally:
        server.shutdown()
        server.server_close()


def request(url: str, method: str = "GET", body=None, headers=None):
    """(status, content type, bytes) of one request; HTTP errors are answers too."""
    data = None if body is None else (body if isinstance(body, bytes) else
                                      json.dumps(body).encode())
    req = urllib.request.Request(url, data=data, method=method, headers=headers or {})
    try:
        with urllib.request.urlopen(req, timeout=60) as r:
            return r.status, r.headers["Content-Type"], r.read()
    except urllib.error.HTTPError as e:
        return e.code, e.headers["Content-Type"], e.read()


def get_json(url: str):
    status, ctype, data = request(url)
    assert ctype == "application/json", (status, data[:200])
    return status, json.loads(data)


def raw_get(base: str, path: str, host: str | None = None):
    """GET with the path sent exactly as written (urllib would normalise '..')."""
    hostport = base.split("//", 1)[1]
    conn = http.client.HTTPConnection(hostport, timeout=30)
    conn.putrequest("GET", path, skip_host=True)
    conn.putheader("Host", host or hostport)
    conn.endheaders()
    r = conn.getresponse()
    out = r.status, r.read()
    conn.close()
    return out


def wait_predicted(base: str, timeout: float = 120.0) -> dict:
    """The list once the model has predicted every scan (it does so in the background)."""
    t0 = time.monotonic()
    while True:
        _, listing = get_json(f"{base}/api/scans?sort=name")
        if listing["pending"] == 0:
            return listing
        assert time.monotonic() - t0 < timeout, "predictions still pending"
        time.sleep(0.2)


def decode_cloud(data: bytes):
    assert data[:4] == b"SKPC"
    n, flags, _ = np.frombuffer(data[4:16], "<u4")
    pts = np.frombuffer(data[16:16 + 12 * n], "<f4").reshape(n, 3)
    cam = np.frombuffer(data[16 + 12 * n:], "<i4")
    return int(n), int(flags), pts, cam


@pytest.fixture
def root(tiny, tmp_path):
    return make_root(tiny, tmp_path / "root")


@pytest.fixture(scope="session")
def predictor(tiny):
    return load_model(tiny["ckpt"])


@pytest.fixture(scope="session")
def plain_ckpt(tiny, tmp_path_factory) -> Path:
    """The tiny checkpoint without its keypoint shape model (as one trained before
    semkp.shape): its predictions have no plausibility."""
    import torch

    from semkp.inference import read_checkpoint
    ckpt = read_checkpoint(tiny["ckpt"])
    meta = ckpt["hyper_parameters"]["meta"]
    assert meta.get("shape_decoder"), "the tiny checkpoint should carry a shape model"
    for key in ("shape_decoder", "shape_decoder_fit"):
        meta.pop(key, None)
    path = tmp_path_factory.mktemp("plain_ckpt") / "plain.ckpt"
    torch.save(ckpt, path)
    return path


class FakePredictions:
    """Predictions with chosen plausibilities (None: no shape model's d2) and placed
    keypoints; `pending` names scans still being predicted."""

    def __init__(self, plausibility: dict, placed: dict | None = None, pending=()):
        self.plausibility, self.placed, self.pending = plausibility, placed or {}, set(pending)

    def describe(self) -> dict:
        return {"kind": "model", "path": None, "n_points": 2048, "method": "shape",
                "shape_model": True}

    def status(self, name: str, key) -> dict:
        if name in self.pending:
            return {"state": "pending", "confidence": None, "plausibility": None, "error": None}
        return {"state": "done", "confidence": np.full(M, 0.9),
                "plausibility": self.plausibility.get(name), "error": None}

    def get(self, name: str, path: Path, key) -> dict:
        placed = np.zeros(M, bool)
        placed[list(self.placed.get(name, []))] = True
        return {"keypoints": np.zeros((M, 3)), "confidence": np.full(M, 0.9),
                "plausibility": self.plausibility.get(name), "placed": placed,
                "method": "shape", "heat": None, "error": None, "source": "model"}


def model_folder(root: Path, predictor, **kw) -> ScanFolder:
    return ScanFolder(root, CATTLE, ModelPredictions(predictor, root / io.CLOUDS, **PREDICT_OPTS), **kw)


# ----------------------------------------------------------------------------- the list
def test_list_gives_each_scans_state_and_broken_files_their_reason(root):
    with serving(ScanFolder(root, CATTLE)) as base:
        status, listing = get_json(f"{base}/api/scans")
    assert status == 200 and listing["pending"] == 0
    rows = {r["name"]: r for r in listing["scans"]}
    assert [r["name"] for r in listing["scans"]] == sorted(rows)  # sort=name by default
    assert set(rows) == {*ANNOTATED, *UNANNOTATED, "broken_ply", "broken_csv", "cameras"}
    for name in ANNOTATED:
        assert rows[name]["state"] == "annotated" and rows[name]["n_points"] == 2048
    for name in (*UNANNOTATED, "cameras"):
        assert rows[name]["state"] == "neither" and rows[name]["error"] is None
    assert rows["broken_ply"]["state"] == "broken" and rows["broken_ply"]["n_points"] is None
    assert rows["broken_ply"]["error"] == (f"{root / io.CLOUDS / 'broken_ply.ply'}: PLY header "
                                           "has no end_header")
    assert rows["broken_csv"]["state"] == "broken" and rows["broken_csv"]["n_points"] == 2048
    assert rows["broken_csv"]["error"] == (f"{root / io.ANNOTATIONS / 'broken_csv.csv'}: row 2 "
                                           "has 2 values, expected 3 (x,y,z)")
    assert all(r["min_confidence"] is None and r["prediction"] is None for r in rows.values())


def test_list_with_a_model_is_a_review_queue_least_confident_first(root, predictor):
    folder = model_folder(root, predictor)
    with serving(folder) as base:
        rows = {r["name"]: r for r in wait_predicted(base)["scans"]}
        _, queue = get_json(f"{base}/api/scans?sort=doubt")
        _, by_state = get_json(f"{base}/api/scans?sort=state")
        status, bad = get_json(f"{base}/api/scans?sort=size")
    for name in (*ANNOTATED, *UNANNOTATED, "cameras"):
        p = predict_scan(predictor, root / io.CLOUDS / f"{name}.ply", **PREDICT_OPTS)
        j = int(p.confidence.argmin())
        assert rows[name]["prediction"] == "done"
        assert rows[name]["min_confidence"] == round(float(p.confidence[j]), 6)
        assert rows[name]["doubtful_keypoint"] == CATTLE.names[j]
        assert rows[name]["low_confidence"] == bool(p.confidence[j] < 0.6)
        # the shape model's d2 of the refined keypoints
        assert rows[name]["plausibility"] == round(float(p.plausibility), 4)
    assert rows["test_0002"]["state"] == "predicted" and rows["test_0000"]["state"] == "annotated"
    assert rows["broken_ply"]["prediction"] is None  # nothing to predict on
    conf = [r["min_confidence"] for r in queue["scans"]]
    assert conf[:6] == sorted(conf[:6]) and all(c is not None for c in conf[:6])
    assert [r["name"] for r in queue["scans"][6:]] == ["broken_ply"]  # no prediction: last
    assert [r["state"] for r in by_state["scans"]][:1] == ["broken"]
    assert rows["broken_ply"]["plausibility"] is None
    assert status == 400 and bad["error"] == ("sort=size: expected one of name, doubt, "
                                              "plausibility, state")


def test_sort_plausibility_puts_the_least_plausible_shapes_first(root):
    d2 = {"test_0000": 3.0, "test_0001": 50.0, "test_0003": 50.0, "cameras": 7.5}
    folder = ScanFolder(root, CATTLE, FakePredictions(d2, {"test_0001": [2, 4]},
                                                      pending=["broken_csv"]))
    with serving(folder) as base:
        _, listing = get_json(f"{base}/api/scans?sort=plausibility")
        _, pred = get_json(f"{base}/api/scans/test_0001/prediction")
        _, none = get_json(f"{base}/api/scans/test_0002/prediction")
    # highest d2 first (a tie by name), then the rest by name: test_0002 has a prediction
    # without a d2, broken_csv's is pending, broken_ply has none (its PLY is unreadable)
    assert [r["name"] for r in listing["scans"]] == [
        "test_0001", "test_0003", "cameras", "test_0000", "broken_csv", "broken_ply",
        "test_0002"]
    assert [r["plausibility"] for r in listing["scans"]] == [50.0, 50.0, 7.5, 3.0, None,
                                                              None, None]
    assert listing["pending"] == 1
    assert pred["plausibility"] == 50.0 and pred["method"] == "shape"
    assert pred["placed"] == [False, False, True, False, True, False]
    assert none["plausibility"] is None and none["placed"] == [False] * M


# ----------------------------------------------------------------------------- clouds
def test_cloud_is_compact_binary_with_any_camera_ids(root):
    with serving(ScanFolder(root, CATTLE)) as base:
        status, ctype, data = request(f"{base}/api/scans/cameras/cloud")
        status0, _, data0 = request(f"{base}/api/scans/test_0000/cloud")
        bad, _, err = request(f"{base}/api/scans/broken_ply/cloud")
        missing, _, err404 = request(f"{base}/api/scans/nosuch/cloud")
    assert status == status0 == 200 and ctype == "application/octet-stream"
    ply = io.read_ply(root / io.CLOUDS / "cameras.ply")
    n, flags, pts, cam = decode_cloud(data)
    assert n == 2048 and flags == 1 and len(data) == 16 + 16 * n  # 16 bytes a point, no JSON
    np.testing.assert_array_equal(pts, ply["points"])
    np.testing.assert_array_equal(cam, np.resize(CAMERA_IDS, n))
    n0, _, pts0, cam0 = decode_cloud(data0)
    ref = io.read_ply(root / io.CLOUDS / "test_0000.ply")
    np.testing.assert_array_equal(pts0, ref["points"])
    np.testing.assert_array_equal(cam0, ref["camera"])
    assert bad == 400 and json.loads(err)["error"].endswith("broken_ply.ply: PLY header has "
                                                            "no end_header")
    assert missing == 404 and "no scan 'nosuch'" in json.loads(err404)["error"]


def test_prediction_and_heat_are_the_models_on_the_whole_cloud(root, predictor):
    with serving(model_folder(root, predictor)) as base:
        status, pred = get_json(f"{base}/api/scans/test_0002/prediction")
        _, ctype, heat = request(f"{base}/api/scans/test_0002/heat")
        _, scan = get_json(f"{base}/api/scans/test_0002")
    p = predict_scan(predictor, root / io.CLOUDS / "test_0002.ply", **PREDICT_OPTS)
    assert status == 200 and ctype == "application/octet-stream"
    np.testing.assert_array_equal(pred["keypoints"], p.keypoints.astype(np.float64))
    assert pred["confidence"] == [round(float(c), 6) for c in p.confidence]
    assert pred["low_confidence"] == [bool(c < 0.6) for c in p.confidence]
    assert pred["has_heat"] is True
    assert pred["method"] == "refined" and pred["placed"] == [False] * M
    assert pred["plausibility"] == round(float(p.plausibility), 4) == scan["plausibility"]
    assert heat[:4] == b"SKPH"
    n, m, _ = np.frombuffer(heat[4:16], "<u4")
    assert (n, m) == (2048, M) and len(heat) == 16 + n * m
    np.testing.assert_array_equal(np.frombuffer(heat[16:], np.uint8).reshape(n, m),
                                  quantize_heat(p.heat))
    assert scan["annotation"] == {"keypoints": None, "version": None, "error": None}


def test_method_auto_decodes_with_the_shape_model_and_says_what_it_placed(root, predictor):
    folder = ScanFolder(root, CATTLE, ModelPredictions(predictor, root / io.CLOUDS,
                                                       **{**PREDICT_OPTS, "method": "auto"}))
    with serving(folder) as base:
        _, pred = get_json(f"{base}/api/scans/test_0003/prediction")
        _, info = get_json(f"{base}/api/info")
    p = predict_scan(predictor, root / io.CLOUDS / "test_0003.ply",
                     **{**PREDICT_OPTS, "method": "shape"})
    assert info["model"]["method"] == "shape" and info["model"]["shape_model"] is True
    assert pred["method"] == "shape"
    np.testing.assert_array_equal(pred["keypoints"], p.keypoints.astype(np.float64))
    assert pred["plausibility"] == round(float(p.plausibility), 4)
    assert pred["placed"] == [bool(v) for v in p.placed]


def test_a_checkpoint_without_a_shape_model_has_no_plausibility(root, plain_ckpt):
    from semkp.annotate.app import build_folder
    folder = build_folder(_cfg(f"root={root}", f"ckpt={plain_ckpt}"))  # method=auto
    with serving(folder) as base:
        by_name = wait_predicted(base)
        _, listing = get_json(f"{base}/api/scans?sort=plausibility")
        _, pred = get_json(f"{base}/api/scans/test_0002/prediction")
        _, info = get_json(f"{base}/api/info")
    assert info["model"]["method"] == "refined" and info["model"]["shape_model"] is False
    assert all(r["plausibility"] is None for r in listing["scans"])
    assert listing["scans"] == by_name["scans"]  # no d2 anywhere: the name order
    assert sum(r["prediction"] == "done" for r in listing["scans"]) == 6
    assert pred["method"] == "refined" and pred["plausibility"] is None
    assert pred["placed"] == [False] * M


def test_method_shape_on_a_checkpoint_without_a_shape_model_is_one_line(root, plain_ckpt,
                                                                         capsys):
    from semkp.annotate.app import main
    assert main(_cfg(f"root={root}", f"ckpt={plain_ckpt}", "method=shape")) == 1
    assert capsys.readouterr().err.strip() == (
        f"error: {plain_ckpt}: method=shape: the checkpoint carries no keypoint shape model "
        "(train it with semkp.train, or add one: python -m semkp.shape ckpt=PATH)")


def test_without_a_model_prediction_and_heat_say_how_to_get_one(root):
    with serving(ScanFolder(root, CATTLE)) as base:
        s1, body1 = get_json(f"{base}/api/scans/test_0002/prediction")
        s2, _, body2 = request(f"{base}/api/scans/test_0002/heat")
    assert s1 == s2 == 404
    assert "no predictions: start annotate with ckpt=PATH" in body1["error"]


def test_predictions_read_from_semkp_predict_files(root, tiny):
    summary = predict_path(tiny["ckpt"], root, progress=False, log=lambda s: None, png=False)
    assert summary.done == 6  # every scan but broken_ply
    folder = ScanFolder(root, CATTLE, FilePredictions(root / "predictions", CATTLE))
    with serving(folder) as base:
        _, listing = get_json(f"{base}/api/scans?sort=doubt")
        _, pred = get_json(f"{base}/api/scans/test_0003/prediction")
        s, body = get_json(f"{base}/api/scans/test_0003/heat")
    info = json.loads((root / "predictions" / "test_0003.json").read_text())
    assert pred["keypoints"] == [k["position"] for k in info["keypoints"]]
    assert pred["confidence"] == [k["confidence"] for k in info["keypoints"]]
    assert pred["has_heat"] is False
    # predict's method=auto on a checkpoint with a shape model: its d2 and placed keypoints
    assert info["method"] == pred["method"] == "shape"
    assert pred["plausibility"] == info["plausibility"] is not None
    assert pred["placed"] == [k["placed"] for k in info["keypoints"]]
    assert s == 404 and "predictions read from files carry none" in body["error"]
    rows = {r["name"]: r for r in listing["scans"]}
    assert rows["test_0003"]["min_confidence"] == min(k["confidence"] for k in info["keypoints"])
    assert rows["test_0003"]["state"] == "predicted"
    assert rows["test_0003"]["plausibility"] == info["plausibility"]


# ----------------------------------------------------------------------------- saving
def test_save_writes_the_csv_atomically_in_schema_order(root):
    kp = io.read_ply(root / io.CLOUDS / "test_0002.ply")["points"][[5, 50, 500, 900, 1300, 2000]]
    body = {"keypoints": kp.astype(np.float64).tolist(), "base_version": None}
    with serving(ScanFolder(root, CATTLE)) as base:
        status, ctype, out = request(f"{base}/api/scans/test_0002/annotation", "PUT", body)
        _, scan = get_json(f"{base}/api/scans/test_0002")
    csv = root / io.ANNOTATIONS / "test_0002.csv"
    assert status == 200, out
    assert json.loads(out) == {"version": file_version(csv), "preprocess": None}
    np.testing.assert_array_equal(io.read_annotations(csv, M), kp)  # float32 values, exactly
    assert len(csv.read_text().splitlines()) == M
    assert scan["state"] == "annotated" and scan["annotation"]["version"] == file_version(csv)
    assert not [p for p in (root / io.ANNOTATIONS).iterdir() if p.name.startswith(".")]


def test_a_save_over_a_changed_file_is_refused_until_forced(root):
    csv = root / io.ANNOTATIONS / "test_0000.csv"
    with serving(ScanFolder(root, CATTLE)) as base:
        _, scan = get_json(f"{base}/api/scans/test_0000")
        opened = scan["annotation"]
        theirs = "0.1,0.2,0.3\n" * M
        csv.write_text(theirs)  # someone else saves meanwhile
        mine = {"keypoints": [[1.0, 2.0, 3.0]] * M, "base_version": opened["version"]}
        status, _, out = request(f"{base}/api/scans/test_0000/annotation", "PUT", mine)
        assert status == 409
        assert json.loads(out)["error"] == (
            f"{csv}: was changed on disk since this scan was opened (by another person or "
            "program); not overwritten: reload the scan to see it, or save again to overwrite it")
        assert csv.read_text() == theirs
        # created by someone else after the page opened a scan that had no CSV
        other = root / io.ANNOTATIONS / "test_0003.csv"
        other.write_text(theirs)
        s2, _, out2 = request(f"{base}/api/scans/test_0003/annotation", "PUT",
                              {"keypoints": mine["keypoints"], "base_version": None})
        assert s2 == 409 and "was created on disk since" in json.loads(out2)["error"]
        # the page's second save says force
        s3, _, out3 = request(f"{base}/api/scans/test_0000/annotation", "PUT",
                              {**mine, "force": True})
        assert s3 == 200 and json.loads(out3)["version"] == file_version(csv)
        np.testing.assert_array_equal(io.read_annotations(csv, M), [[1.0, 2.0, 3.0]] * M)
        # from the new version on, saves go through without force
        s4, _, _ = request(f"{base}/api/scans/test_0000/annotation", "PUT",
                           {"keypoints": mine["keypoints"], "base_version": file_version(csv)})
        assert s4 == 200


@pytest.mark.parametrize("body, problem", [
    ({"keypoints": [[0.0, 0.0, 0.0]] * (M - 1)}, f"5 keypoints sent, the schema has {M}"),
    ({"keypoints": [[0.0, 0.0, 0.0]] * (M - 1) + [[float("nan"), 0.0, 0.0]]},
     "keypoint 6 has NaN or infinite coordinates"),
    ({"keypoints": [[1e400, 0.0, 0.0]] + [[0.0, 0.0, 0.0]] * (M - 1)},
     "keypoint 1 has NaN or infinite coordinates"),
    ({"keypoints": [[0.0, 0.0, 0.0]] * (M - 1) + [[0, 10 ** 400, 0]]},
     "keypoint 6 has NaN or infinite coordinates"),
    ({"keypoints": [None] + [[0.0, 0.0, 0.0]] * (M - 1)},
     f"keypoint 1 is not placed; place all {M} before saving"),
    ({"keypoints": [[0.0, "a", 0.0]] * M}, "keypoint 1 is not three numbers [x, y, z]"),
    ({"keypoints": [[0.0, 0.0]] * M}, "keypoint 1 is not three numbers [x, y, z]"),
    ({"points": []}, "save needs 'keypoints': a list of [x, y, z]"),
    ([1, 2], "save needs a JSON object {keypoints, base_version}"),
])
def test_bad_saves_are_refused_with_one_line_and_write_nothing(root, body, problem):
    csv = root / io.ANNOTATIONS / "test_0000.csv"
    before = csv.read_bytes()
    if isinstance(body, dict):
        body = {**body, "base_version": file_version(csv)}
    with serving(ScanFolder(root, CATTLE)) as base:
        status, _, out = request(f"{base}/api/scans/test_0000/annotation", "PUT", body)
    assert status == 400 and json.loads(out)["error"] == f"{csv}: {problem}"
    assert csv.read_bytes() == before


def test_not_json_and_unknown_scans_are_refused(root):
    with serving(ScanFolder(root, CATTLE)) as base:
        s1, _, out1 = request(f"{base}/api/scans/test_0000/annotation", "PUT", b"{not json")
        s2, _, out2 = request(f"{base}/api/scans/nosuch/annotation", "PUT",
                              {"keypoints": [[0.0, 0.0, 0.0]] * M, "base_version": None})
        s3, _, _ = request(f"{base}/api/nothing")
    assert s1 == 400 and json.loads(out1)["error"].startswith("request body is not JSON")
    assert s2 == 404 and "no scan 'nosuch'" in json.loads(out2)["error"]
    assert s3 == 404
    assert not (root / io.ANNOTATIONS / "nosuch.csv").exists()


def test_paths_outside_root_and_static_are_refused(root, tmp_path):
    secret = tmp_path / "secret.ply"
    shutil.copy(root / io.CLOUDS / "test_0000.ply", secret)
    (tmp_path / "secret.csv").write_text("secret\n")
    evil_scans = ["..%2Fsecret", "..%2F..%2Fsecret", "%2E%2E%2Fsecret", ".hidden",
                  "%2Fetc%2Fpasswd", "test_0000%00", "..", "a%5C..%5Csecret"]
    with serving(ScanFolder(root, CATTLE)) as base:
        for name in evil_scans:
            for tail in ("", "/cloud", "/prediction"):
                status, body = raw_get(base, f"/api/scans/{name}{tail}")
                assert status == 404, (name, tail, body[:100])
                assert b"no scan" in body and b"secret\n" not in body
            s, _, _ = request(f"{base}/api/scans/{name}/annotation", "PUT",
                              {"keypoints": [[0.0, 0.0, 0.0]] * M, "base_version": None})
            assert s == 404
        for path in ("/static/../folder.py", "/static/..%2Ffolder.py", "/static/%2E%2E/app.py",
                     "/static/vendor/../../server.py", "/static/.%2E/.%2E/semkp/io.py",
                     "/static//etc/passwd", "/../../etc/passwd", "/static/.hidden"):
            status, body = raw_get(base, path)
            assert status == 404 and b"import" not in body, path
        assert raw_get(base, "/static/vendor/three/LICENSE")[0] == 200
    assert sorted(p.name for p in tmp_path.iterdir()) == ["root", "secret.csv", "secret.ply"]
    assert (tmp_path / "secret.csv").read_text() == "secret\n"


def test_requests_naming_another_host_are_refused(root):
    with serving(ScanFolder(root, CATTLE)) as base:
        status, body = raw_get(base, "/api/scans", host="attacker.example:8765")
        ok, _ = raw_get(base, "/api/scans", host="localhost:8765")
    assert status == 403 and b"Host header" in body
    assert ok == 200


def test_the_page_and_vendored_three_are_served_and_nothing_is_remote(root):
    static = REPO / "semkp" / "annotate" / "static"
    with serving(ScanFolder(root, CATTLE)) as base:
        s, ctype, page = request(f"{base}/")
        s2, ctype2, three = request(f"{base}/static/vendor/three/three.module.min.js")
        s3, _, _ = request(f"{base}/static/vendor/three/addons/controls/OrbitControls.js")
        _, info = get_json(f"{base}/api/info")
    assert s == s2 == s3 == 200 and ctype.startswith("text/html")
    assert ctype2.startswith("text/javascript") and b"REVISION" in three
    assert b'"three": "/static/vendor/three/three.module.min.js"' in page
    for f in [*static.glob("*.html"), *static.glob("*.js"), *static.glob("*.css")]:
        text = f.read_text()
        assert "http://" not in text and "https://" not in text, f  # no CDN, no remote fetch
    assert [k["name"] for k in info["keypoints"]] == list(CATTLE.names)
    assert info["keypoints"][0]["color"] == "#1f77b4"  # semkp.viz.keypoint_palette: tab10
    assert info["model"] is None and info["preprocess"] is False


# ----------------------------------------------------------------------------- preprocess
def test_a_save_with_preprocess_writes_the_npz_in_the_background(root):
    jobs = PreprocessJobs(root, PreprocessSettings(m=M, n_points=2048))
    folder = ScanFolder(root, CATTLE, jobs=jobs)
    pts = io.read_ply(root / io.CLOUDS / "test_0003.ply")["points"]
    rows = [3, 300, 700, 1100, 1500, 1900]
    body = {"keypoints": pts[rows].astype(np.float64).tolist(), "base_version": None}
    with serving(folder) as base:
        status, _, out = request(f"{base}/api/scans/test_0003/annotation", "PUT", body)
        assert status == 200
        assert json.loads(out)["preprocess"]["state"] in ("queued", "running", "done")
        jobs.close()  # waits for the queued job
        _, listing = get_json(f"{base}/api/scans")
    row = next(r for r in listing["scans"] if r["name"] == "test_0003")
    assert row["preprocess"]["state"] == "done", row["preprocess"]
    scan = io.read_npz(root / io.PREPROCESSED / "test_0003.npz")
    np.testing.assert_array_equal(scan.points[scan.keypoint_index], pts[rows])  # n == n_points
    assert scan.geodesic.shape == (2048, M)


def test_a_failed_preprocess_is_reported_on_the_row(root):
    jobs = PreprocessJobs(root, PreprocessSettings(m=M, n_points=2048))
    folder = ScanFolder(root, CATTLE, jobs=jobs)
    body = {"keypoints": [[50.0, 50.0, 50.0]] * M, "base_version": None}  # far from the cloud
    with serving(folder) as base:
        assert request(f"{base}/api/scans/test_0002/annotation", "PUT", body)[0] == 200
        jobs.close()
        _, scan = get_json(f"{base}/api/scans/test_0002")
    assert scan["preprocess"]["state"] == "failed"
    assert scan["preprocess"]["message"].startswith(f"{root / io.ANNOTATIONS / 'test_0002.csv'}: "
                                                    "keypoint 0 is ")
    assert not (root / io.PREPROCESSED / "test_0002.npz").exists()


# ----------------------------------------------------------------------------- the command
def test_ckpt_pretrained_without_a_bundled_model_is_one_line(monkeypatch):
    import semkp
    monkeypatch.delattr(semkp, "pretrained", raising=False)
    monkeypatch.setitem(sys.modules, "semkp.pretrained", None)  # as if it were not installed
    with pytest.raises(SemkpError) as e:
        resolve_checkpoint("pretrained")
    assert str(e.value) == "ckpt=pretrained: no bundled model in this installation; pass ckpt=PATH"
    assert resolve_checkpoint("~/run/last.ckpt") == Path.home() / "run" / "last.ckpt"


def test_ckpt_pretrained_is_the_bundled_models_path(monkeypatch, tmp_path):
    import types

    import semkp
    fake = types.ModuleType("semkp.pretrained")
    fake.path = lambda: tmp_path / "bundled.ckpt"
    monkeypatch.setitem(sys.modules, "semkp.pretrained", fake)
    monkeypatch.setattr(semkp, "pretrained", fake, raising=False)
    assert resolve_checkpoint("pretrained") == tmp_path / "bundled.ckpt"


def _cfg(*overrides):
    with initialize_config_dir(config_dir=CONF_DIR, version_base="1.3"):
        return compose("annotate", overrides=list(overrides))


def test_config_builds_the_folder_with_model_and_preprocess(root, tiny):
    from semkp.annotate.app import build_folder
    folder = build_folder(_cfg(f"root={root}", f"ckpt={tiny['ckpt']}", "preprocess=true",
                               "n_points=2048"))
    assert isinstance(folder.predictions, ModelPredictions)
    assert folder.jobs.settings == PreprocessSettings(m=M, n_points=2048)
    assert folder.info()["model"]["path"] == str(tiny["ckpt"])
    assert folder.low_confidence == 0.6  # the tiny checkpoint carries no calibrated threshold
    assert build_folder(_cfg(f"root={root}", "low_confidence=0.3")).low_confidence == 0.3
    from semkp.inference import low_confidence_of
    assert low_confidence_of({"low_confidence": 0.42}) == (0.42, "checkpoint")  # calibrated
    (root / "predictions").mkdir()
    plain = build_folder(_cfg(f"root={root}"))  # ROOT/predictions/ exists: read from there
    assert isinstance(plain.predictions, FilePredictions) and plain.jobs is None


@pytest.mark.parametrize("overrides, line", [
    ([], "error: annotate needs root=DIR (a folder with clouds/*.ply, in the original layout)"),
    (["root={tmp}/nowhere"], "error: {tmp}/nowhere: root folder not found"),
    (["root={tmp}"], "error: {tmp}: no 'clouds' folder (expected ROOT/clouds/*.ply)"),
    (["root={root}", "ckpt={tmp}/missing.ckpt"], "error: {tmp}/missing.ckpt: checkpoint not found"),
    (["root={root}", "low_confidence=2"],
     "error: low_confidence=2.0: expected a peak heat in [0, 1]"),
    (["root={root}", "predictions={tmp}/nopred"],
     "error: {tmp}/nopred: predictions folder not found"),
])
def test_bad_options_are_one_line_and_exit_1(root, tmp_path, capsys, overrides, line):
    from semkp.annotate.app import main
    fill = lambda s: s.format(tmp=tmp_path, root=root)
    assert main(_cfg(*map(fill, overrides))) == 1
    assert capsys.readouterr().err.strip() == fill(line)


def test_python_m_semkp_annotate_serves_the_folder_and_prints_its_url(root):
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    proc = subprocess.Popen([sys.executable, "-m", "semkp.annotate", f"root={root}", "port=0"],
                            cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env=env)
    try:
        line = proc.stdout.readline()
        assert line.startswith(f"annotate: 7 scan(s) in {root}; open http://127.0.0.1:"), line
        url = line.split("open ", 1)[1].split()[0]
        _, listing = get_json(f"{url}api/scans")
        assert len(listing["scans"]) == 7
    finally:
        proc.terminate()
        proc.wait(timeout=30)
