"""report.html and kinid view without a browser: structure, size, names as data, the CLI."""

from __future__ import annotations

import copy
import json
import re
import threading
import urllib.request

import numpy as np
import pytest
from click.testing import CliRunner

import kinid
from kinid.cli.main import cli
from kinid.recording.io import read_recording
from kinid.view.page import scene_json
from kinid.view.report import REPORT_FILE_HTML, model_page, run_page
from kinid.view.scene import build_scene, verdict_class
from kinid.view.server import ViewServer
from kinid.view.visuals import read_visuals

from .conftest import REPO

KNEE = REPO / "models" / "knee_1dof.urdf"
HAND = REPO / "models" / "hand.urdf"
EVIL = "<img src=x onerror=alert(1)>"
CLOSE = "a</script><script>alert(2)</script>"
EVIL_MJCF = f"""<mujoco model="evil">
  <worldbody>
    <body name="{EVIL.replace("<", "&lt;").replace(">", "&gt;")}" pos="0 0 0.1">
      <joint name="{CLOSE.replace("<", "&lt;").replace(">", "&gt;")}" type="hinge" axis="0 1 0"/>
      <geom type="capsule" fromto="0 0 0 0 0 -0.3" size="0.02"/>
      <body name="child" pos="0 0 -0.3">
        <joint name="knee" type="hinge" axis="1 0 0"/>
        <geom type="box" size="0.02 0.03 0.1" pos="0 0 -0.1"/>
        <geom type="mesh" mesh="gone"/>
      </body>
    </body>
  </worldbody>
  <asset><mesh name="gone" file="missing_tibia.stl"/></asset>
</mujoco>
"""


def _invoke(*args):
    return CliRunner().invoke(cli, [str(a) for a in args])


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    """A finished 2-epoch run of the knee on simulated data."""
    root = tmp_path_factory.mktemp("view")
    result = _invoke("simulate", "--robot", KNEE, "--out", root / "sim", "--frames", 200)
    assert result.exit_code == 0, result.output
    out = root / "run"
    data = root / "sim" / "data.npz"
    result = _invoke("identify", "--robot", KNEE, "--data", data, "--epochs", "2", "--out", out)
    assert result.exit_code == 0, result.output
    return out


def _scene_of(page: str) -> dict:
    match = re.search(
        r'<script id="kinid-scene" type="application/json">(.*?)</script>', page, re.S
    )
    assert match, "no scene in the page"
    return json.loads(match.group(1))


def _self_contained(page: str) -> None:
    assert not re.search(r"""(src|href)\s*=\s*["']?(https?:)?//""", page), "fetches something"
    assert "<link" not in page and "import(" not in page
    assert page.count("<script") == 2 and page.count("</script>") == 2


def test_every_run_writes_a_self_contained_report_html(run_dir) -> None:
    page = (run_dir / REPORT_FILE_HTML).read_text(encoding="utf-8")
    _self_contained(page)
    scene = _scene_of(page)
    report = json.loads((run_dir / "report.json").read_text())
    assert [line["joint"] for line in scene["lines"]] == list(report["joints"])
    assert scene["frames"] == 200 and scene["tracked"]  # every frame of a short recording
    for joint in report["joints"]:
        assert f"<td>{joint}</td>" in page
    assert "data:image/png;base64," in page  # training.png and axes.png inlined
    assert scene["visuals"], "the knee's cylinders"
    rms = [t["rms_mm"] for t in scene["tracked"] if t["rms_mm"] is not None]
    assert rms and max(rms) < 50.0  # measured and predicted are in the same frame


def test_kinid_report_rewrites_it_for_an_old_run(run_dir, tmp_path) -> None:
    out = tmp_path / "again.html"
    result = _invoke("report", run_dir, "--html", "--out", out)
    assert result.exit_code == 0, result.output
    assert "wrote" in result.output and out.stat().st_size > 10_000
    scene = _scene_of(out.read_text(encoding="utf-8"))
    assert scene["tracked"], "the recording was found again"


def test_a_directory_without_a_report_is_one_line(tmp_path) -> None:
    result = _invoke("report", tmp_path, "--html")
    assert result.exit_code != 0 and "no report.json" in result.output
    assert "Traceback" not in result.output and len(result.output.strip().splitlines()) == 1
    (tmp_path / "report.json").write_text('{"version": 1}')
    result = _invoke("report", tmp_path, "--html")
    assert result.exit_code != 0 and "older or other kinid" in result.output


def test_names_are_data_not_markup(tmp_path) -> None:
    path = tmp_path / "evil.xml"
    path.write_text(EVIL_MJCF)
    page = model_page(path)
    _self_contained(page)  # exactly our two scripts: the names did not close or open one
    assert EVIL not in page and "<img" not in page
    scene = _scene_of(page)
    assert EVIL in [b["name"] for b in scene["bodies"]]
    assert CLOSE in scene["angles"]["names"] if "angles" in scene else True
    assert "missing_tibia.stl (not found)" in scene["missing_meshes"]
    assert "meshes not found" in page  # one clear line; the bodies are drawn as frames


def test_scene_json_escapes_script_breakers() -> None:
    assert json.loads(scene_json({"std": float("nan"), "x": [float("inf")]})) == {
        "std": None,
        "x": [None],
    }
    text = scene_json({"name": "</script><!--&"})
    assert "<" not in text and ">" not in text and "&" not in text
    assert json.loads(text)["name"] == "</script><!--&"


def test_the_scene_puts_measured_and_predicted_in_one_frame() -> None:
    recording = read_recording(REPO / "models" / "hand_demo.npz")
    model = kinid.load_robot(HAND)
    identified = copy.deepcopy(model)
    for body in recording.bodies:
        identified.add_tracker(body)
    angles = np.zeros((recording.n_frames, model.n_dof))
    report = {"data": {"anchor": "ZF_MCP"}, "joints": {}}
    scene = build_scene(model, identified, angles, recording, report, max_frames=50)
    assert scene["frames"] == 50 and len(scene["frame_index"]) == 50
    assert {t["name"] for t in scene["tracked"]} == set(recording.bodies)
    anchor = next(t for t in scene["tracked"] if t["name"] == "ZF_MCP")
    assert anchor["rms_mm"] == pytest.approx(0.0, abs=1e-3)  # the anchor places the chain


def test_verdict_classes() -> None:
    assert verdict_class("well determined") == "determined"
    assert verdict_class("poorly determined: it moves only 2° in the data") == "poorly"
    assert verdict_class("not determined (the axis)") == "not"
    assert verdict_class(None) == "unknown"


def test_urdf_visuals_and_packages(tmp_path, monkeypatch) -> None:
    package = tmp_path / "share" / "my_robot"
    (package / "meshes").mkdir(parents=True)
    (package / "meshes" / "tri.obj").write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")
    urdf = tmp_path / "robot.urdf"
    urdf.write_text(
        '<robot name="r"><link name="base"><visual><origin xyz="0 0 1" rpy="0 0 0"/>'
        '<geometry><mesh filename="package://my_robot/meshes/tri.obj"/></geometry></visual>'
        '<visual><geometry><box size="1 2 3"/></geometry></visual></link></robot>'
    )
    monkeypatch.setenv("ROS_PACKAGE_PATH", str(tmp_path / "share"))
    visuals = read_visuals(urdf)
    assert visuals["missing_meshes"] == []
    assert [v["type"] for v in visuals["visuals"]] == ["mesh", "box"]
    assert visuals["visuals"][1]["size"] == [0.5, 1.0, 1.5]
    assert len(visuals["meshes"]) == 1


def test_the_live_view_serves_the_page_on_localhost(run_dir) -> None:
    with ViewServer(lambda: run_page_of(run_dir)) as server:
        thread = threading.Thread(target=server.serve_forever, daemon=True)
        thread.start()
        assert server.url.startswith("http://127.0.0.1:")
        with urllib.request.urlopen(server.url, timeout=60) as answer:
            page = answer.read().decode("utf-8")
        assert answer.status == 200 and _scene_of(page)["lines"]
        with pytest.raises(urllib.error.HTTPError):
            urllib.request.urlopen(server.url + "etc/passwd", timeout=10)
        server.httpd.shutdown()


def run_page_of(directory) -> str:
    from kinid.view.report import load_run_dir

    parts = load_run_dir(directory)
    notes = parts.pop("notes")
    keys = ("start", "identified", "angles", "recording", "report")
    return run_page(*(parts[k] for k in keys), model_path=parts["model_path"], notes=notes)


def test_view_and_report_are_light_commands() -> None:
    import subprocess
    import sys

    code = (
        "import sys, kinid.cli.main, kinid.view.server; "
        "print(sorted(m for m in ('trimesh', 'matplotlib', 'selenium') if m in sys.modules))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


def test_a_grid_gets_an_index_linking_every_run_report(run_dir, tmp_path) -> None:
    from types import SimpleNamespace

    from kinid.view.grid_index import write_grid_index

    (tmp_path / "table.csv").write_text("model,val_mse\n<b>knee</b>,1e-6\n")
    (tmp_path / "loss_curves.png").write_bytes(b"\x89PNG")
    tasks = [
        SimpleNamespace(out=str(run_dir), recording="sim", label="knee", reg="ae", seed=0),
        SimpleNamespace(
            out=str(tmp_path / "gone"), recording="sim", label="knee", reg="ae", seed=1
        ),
    ]
    page = write_grid_index(tmp_path, tasks).read_text(encoding="utf-8")
    assert "&lt;b&gt;knee&lt;/b&gt;" in page and "<b>" not in page
    assert 'src="loss_curves.png"' in page and "not written" in page
    assert page.count("report.html</a>") == 1 and "/report.html" in page


def test_an_array_with_infinities_in_the_scene_becomes_json_nulls():
    """A calibration's undetermined std is inf; report.html was not written for it."""
    import numpy as np

    from kinid.view.page import scene_json

    text = scene_json({"std": np.array([1.0, np.inf, np.nan]), "x": float("inf")})
    assert text == '{"std":[1.0,null,null],"x":null}'
