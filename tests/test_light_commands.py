"""Commands that need no tensors do not import torch (issue 27); ``kinid``'s names load lazily."""

from __future__ import annotations

import ast
import importlib
import json
import subprocess
import sys

import kinid
from kinid.model.kinematic_model import KinematicModel

from .conftest import REPO

LIGHT = [
    ["--version"],
    ["--help"],
    ["plugins", "--all"],
    ["plugins", "--json"],
    ["data", str(REPO / "models" / "hand_demo.npz")],
    ["show", str(REPO / "models" / "hand.urdf")],
    ["show", str(REPO / "models" / "knee_3dof.xml")],
    ["identify", "--help"],
]

# one fresh interpreter runs every light command in turn and says after each whether torch
# was imported (once it is, the later ones cannot be told apart: the first offender is named)
_SCRIPT = """
import json, sys
import kinid
seen = [["import kinid", "torch" in sys.modules]]
from click.testing import CliRunner
from kinid.cli.main import cli
for args in json.loads(sys.argv[1]):
    result = CliRunner().invoke(cli, args)
    assert result.exit_code == 0, (args, result.output)
    seen.append([" ".join(args), "torch" in sys.modules])
print(json.dumps(seen))
"""


def test_light_commands_do_not_import_torch(tmp_path):
    done = subprocess.run(
        [sys.executable, "-c", _SCRIPT, json.dumps(LIGHT)],
        capture_output=True,
        text=True,
        cwd=tmp_path,
    )
    assert done.returncode == 0, done.stderr
    seen = json.loads(done.stdout)
    first = next((step for step, loaded in seen if loaded), None)
    assert first is None, f"torch was imported by: {first}"
    assert len(seen) == len(LIGHT) + 1


def test_the_kinid_program_exits_without_having_imported_torch(tmp_path):
    done = subprocess.run(
        [sys.executable, "-X", "importtime", "-m", "kinid", "--version"],
        capture_output=True,
        text=True,
        cwd=tmp_path,
    )
    assert done.returncode == 0 and "kinid, version" in done.stdout, done.stderr
    imported = [line.rsplit("|", 1)[-1].strip() for line in done.stderr.splitlines()]
    assert "kinid.cli.main" in imported
    assert not [name for name in imported if name.split(".")[0] == "torch"]


def test_every_public_name_is_importable_from_kinid():
    from kinid import KinematicModel as FromKinid

    assert FromKinid is KinematicModel is kinid.KinematicModel
    assert set(kinid.__all__) <= set(dir(kinid))
    for name in kinid.__all__:
        source = importlib.import_module(kinid._SOURCES[name])
        assert getattr(kinid, name) is getattr(source, name), name


def test_the_lazy_table_the_type_imports_and_all_agree():
    tree = ast.parse((REPO / "kinid" / "__init__.py").read_text())
    checked = next(
        n for n in tree.body if isinstance(n, ast.If) and "TYPE_CHECKING" in ast.unparse(n.test)
    )
    typed = {a.asname: node.module for node in checked.body for a in node.names}
    assert typed == kinid._SOURCES
    assert list(kinid._SOURCES) == kinid.__all__


def test_the_identify_function_is_not_shadowed_by_its_subpackage(monkeypatch):
    from kinid.identify.run import identify

    # importing the subpackage again sets kinid's attribute ``identify`` as a first import does
    monkeypatch.delitem(sys.modules, "kinid.identify")
    package = importlib.import_module("kinid.identify")
    assert package is not kinid.identify
    assert kinid.identify is identify and callable(kinid.identify)
    from kinid import identify as again

    assert again is identify
