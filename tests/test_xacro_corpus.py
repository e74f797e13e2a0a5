"""Real robot descriptions in xacro: every top-level file ``xacro`` itself expands loads in kinid
with FK equal to yourdfpy's on xacro's own expansion (to 1e-9).

The corpus: ``cookie_description`` (a wheeled biped, 12 xacro files, ``package://`` meshes, no
``package.xml``: found as the folder of that name above the file) and the hector quadrotor of
``example-robot-data`` (macro-only files), both installed by the ``test`` extra.
"""

from __future__ import annotations

import re
from pathlib import Path

import pytest

import kinid
from kinid.model.consumers import urdf_fk_error
from kinid.model.export_checks import configurations

xacro = pytest.importorskip("xacro")


def _packages() -> list[Path]:
    folders = []
    try:
        import cookie_description

        folders.append(Path(cookie_description.__file__).parent)
    except ImportError:
        pass
    import site

    for base in site.getsitepackages():
        share = Path(base) / "cmeel.prefix" / "share" / "example-robot-data"
        if share.is_dir():
            folders.append(share)
    return folders


def _top_level(folder: Path) -> list[Path]:
    """The xacro files of ``folder`` that no other file of it includes."""
    files = sorted(folder.rglob("*.xacro"))
    included = set()
    for path in files:
        for name in re.findall(r'<xacro:include\s+filename="([^"]+)"', path.read_text()):
            included.add(Path(name).name)
    return [path for path in files if path.name not in included]


TOP_LEVEL = [path for folder in _packages() for path in _top_level(folder)]


def test_the_corpus_is_installed() -> None:
    """The test extra brings at least one robot description package with xacro files."""
    assert any("cookie_description" in str(p) for p in TOP_LEVEL), TOP_LEVEL


@pytest.mark.parametrize("path", TOP_LEVEL, ids=lambda p: p.name)
def test_a_top_level_xacro_loads_with_xacros_own_fk(path: Path, tmp_path: Path) -> None:
    """Expanded by ``xacro`` itself, read by yourdfpy: kinid's model of the xacro has its FK."""
    try:
        text = xacro.process(str(path))
    except SystemExit:
        pytest.skip("xacro itself does not expand it")
    if "<link" not in text:
        pytest.skip("a macro library: it expands to no link")
    expanded = tmp_path / (path.name.removesuffix(".xacro").removesuffix(".urdf") + ".urdf")
    expanded.write_text(text)
    model = kinid.load_robot(path)
    assert model.source == str(path)
    assert urdf_fk_error(expanded, model, configurations(model)) < 1e-9
