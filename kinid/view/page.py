"""One HTML page holding a scene, the viewer and its controls, with nothing to fetch.

:func:`scene_page` is what ``report.html`` is made of and what ``kinid view`` serves. The scene
goes in as JSON inside ``<script type="application/json">`` with ``<``, ``>`` and ``&`` escaped,
so a body named ``</script>`` stays a name; the viewer (``static/viewer.js``, written for kinid,
no library) is inlined; figures are inlined as ``data:`` URIs. The page opens from disk.
"""

from __future__ import annotations

import base64
import html
import json
import math
from importlib import resources
from pathlib import Path

__all__ = ["scene_json", "scene_page", "png_data_uri", "viewer_js", "CSS"]

CSS = """
body{font:14px/1.45 system-ui,sans-serif;margin:0;color:#222;background:#fff}
header{padding:10px 18px;background:#20324a;color:#fff}header h1{font-size:18px;margin:0}
main{padding:10px 18px;max-width:1400px}
#kv-canvas{width:100%;height:520px;display:block;border:1px solid #ccc;background:#f7f7fa;
cursor:grab}
.kv-bar{display:flex;gap:10px;align-items:center;flex-wrap:wrap;margin:6px 0}
#kv-slider{flex:1;min-width:200px}#kv-ticks{width:100%;height:6px;display:block}
#kv-plot{width:100%;height:170px;display:block;border:1px solid #eee}
.kv-key{margin-right:14px;white-space:nowrap}.kv-key i{display:inline-block;width:18px;height:4px;
margin:0 5px 3px 0;vertical-align:middle}.kv-warn{color:#a40}
table{border-collapse:collapse;margin:6px 0 14px;font-size:13px}
td,th{border:1px solid #ddd;padding:3px 7px;text-align:left;vertical-align:top}
th{background:#f2f4f7}td.num{text-align:right;font-variant-numeric:tabular-nums}
.determined{color:#17702e}.poorly{color:#b86b00}.not{color:#b01010}
img{max-width:100%}h2{font-size:16px;margin:18px 0 6px;border-bottom:1px solid #ddd}
pre{background:#f6f6f6;padding:8px;overflow:auto;font-size:12px}
"""


def viewer_js() -> str:
    """The viewer's source, as shipped in the package."""
    return resources.files("kinid.view").joinpath("static/viewer.js").read_text(encoding="utf-8")


def scene_json(scene: dict) -> str:
    """``scene`` as JSON safe inside a ``<script>`` element."""
    text = json.dumps(_finite(scene), separators=(",", ":"), allow_nan=False, default=_plain)
    return text.replace("<", "\\u003c").replace(">", "\\u003e").replace("&", "\\u0026")


def _finite(value):
    """``value`` with every NaN or infinite float as None (JSON has neither)."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: _finite(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_finite(v) for v in value]
    return value


def _plain(value):
    if hasattr(value, "tolist"):  # an array: its NaN and infinities as None too
        return _finite(value.tolist())
    raise TypeError(f"not JSON: {type(value).__name__}")


def png_data_uri(path: str | Path) -> str | None:
    """``data:image/png;base64,...`` of a PNG file, or None when it is not there."""
    path = Path(path)
    if not path.is_file():
        return None
    return "data:image/png;base64," + base64.b64encode(path.read_bytes()).decode("ascii")


_VIEWER = """
<section id="kv-view">
<canvas id="kv-canvas" aria-label="3D view of the model"></canvas>
<div id="kv-status" class="kv-warn"></div>
<canvas id="kv-ticks" title="red: frames left out as outliers"></canvas>
<div class="kv-bar">
<button id="kv-play" type="button">play</button>
<input id="kv-slider" type="range" min="0" max="0" value="0" aria-label="frame">
<span id="kv-time"></span>
<label>speed <select id="kv-speed"><option value="0.25">0.25×</option>
<option value="0.5">0.5×</option>
<option value="1" selected>1×</option><option value="2">2×</option><option value="5">5×</option>
<option value="20">20×</option></select></label>
</div>
<div class="kv-bar">
<label><input type="checkbox" class="kv-layer" id="kv-model" checked> model</label>
<label><input type="checkbox" class="kv-layer" id="kv-frames" checked> frames</label>
<label><input type="checkbox" class="kv-layer" id="kv-ident" checked> identified lines</label>
<label><input type="checkbox" class="kv-layer" id="kv-start" checked> start lines</label>
<label><input type="checkbox" class="kv-layer" id="kv-unc" checked> uncertainty</label>
<label>× <select id="kv-unc-scale"><option>1</option><option>10</option><option>100</option>
<option>1000</option></select></label>
<label><input type="checkbox" class="kv-layer" id="kv-data" checked> measured vs predicted</label>
<label><input type="checkbox" class="kv-layer" id="kv-arrows" ARROWS> residual arrows</label>
<label><select id="kv-magnify"><option>1</option><option>10</option><option selected>100</option>
<option>1000</option></select></label>
<span id="kv-scale-note"></span>
</div>
<div id="kv-legend"></div>
<p>Drag: turn · shift-drag or right-drag: move · wheel: zoom. Cones: the axis std, tubes: the
line std (magnified by the × chosen). Points: black measured, coloured predicted (green small
→ red the largest residual). Arrows: each pose's residual, orange before (start model's joints
with the identified trackers and base), blue after.</p>
<h2>Joint angles</h2>
<canvas id="kv-plot" aria-label="joint angles over time; click to go to a time"></canvas>
<div id="kv-plot-key"></div>
</section>
"""


def scene_page(scene: dict, title: str, sections: str = "", arrows: bool = False) -> str:
    """A whole HTML page: the scene viewer, then ``sections`` (trusted, already escaped HTML).

    Args:
        scene: What :func:`kinid.view.scene.build_scene` returns (with ``angles`` and visuals).
        title: The page's title (escaped here).
        sections: More HTML after the viewer.
        arrows: Show the residual arrows from the start (a calibration).
    """
    key = "".join(
        f'<span class="kv-key"><i style="background:hsl({j * 360 // max(len(names), 1)},65%,42%)">'
        f"</i>{html.escape(name)}</span>"
        for names in [scene.get("angles", {}).get("names", [])]
        for j, name in enumerate(names)
    )
    viewer = _VIEWER.replace("ARROWS", "checked" if arrows else "").replace(
        '<div id="kv-plot-key"></div>', f'<div id="kv-plot-key">{key}</div>'
    )
    return (
        '<!DOCTYPE html>\n<html lang="en"><head><meta charset="utf-8">'
        f"<title>{html.escape(title)}</title>"
        '<meta name="viewport" content="width=device-width, initial-scale=1">'
        f"<style>{CSS}</style></head><body>"
        f"<header><h1>{html.escape(title)}</h1></header><main>{viewer}{sections}</main>"
        f'<script id="kinid-scene" type="application/json">{scene_json(scene)}</script>'
        f"<script>{viewer_js()}</script></body></html>\n"
    )
