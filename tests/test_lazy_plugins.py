"""Classes registered as a ``kinid.LazyClass``: imported when first used, then checked."""

from __future__ import annotations

import sys
import textwrap

import pytest

import kinid
from kinid.errors import PluginImportError, PluginRegistrationError
from kinid.model.load import read_spec
from kinid.plugins.kinds import KINDS
from kinid.plugins.listing import plugin_listing
from kinid.plugins.manager import (
    get_plugin_manager,
    joint_types,
    regularizers,
    reset_plugin_manager,
)

from .conftest import REPO

REGULARIZER = """
import kinid

class Reg(kinid.Regularizer):
    name = "lazy-reg"
    description = "a regularizer imported when first used"

class NotOne:
    name = "lazy-reg"
"""


@pytest.fixture
def lazy_module(tmp_path, monkeypatch):
    """A module ``lazy_reg_module`` on the path, not imported yet."""
    (tmp_path / "lazy_reg_module.py").write_text(textwrap.dedent(REGULARIZER))
    monkeypatch.syspath_prepend(str(tmp_path))
    yield "lazy_reg_module"
    sys.modules.pop("lazy_reg_module", None)


def _plugin(lazy: kinid.LazyClass):
    class Plugin:
        @staticmethod
        @kinid.hookimpl
        def register_regularizers(register):
            register(lazy)

    return Plugin()


def test_a_lazy_class_is_listed_without_import_and_imported_when_used(register_plugin, lazy_module):
    description = "a regularizer imported when first used"
    lazy = kinid.LazyClass(f"{lazy_module}:Reg", name="lazy-reg", description=description)
    register_plugin(_plugin(lazy), name="lazy")
    assert "lazy-reg" in regularizers() and regularizers().pending("lazy-reg") is lazy
    entry = next(e for e in plugin_listing().plugins if e.name == "lazy")
    assert [(p.name, p.description) for p in entry.provides] == [("lazy-reg", description)]
    assert regularizers().info("lazy-reg").description == description
    assert lazy_module not in sys.modules
    cls = regularizers().get("lazy-reg")
    assert cls is sys.modules[lazy_module].Reg and regularizers().get("lazy-reg") is cls
    assert regularizers().pending("lazy-reg") is None and regularizers().info("lazy-reg") is cls


def test_an_undeclared_attribute_imports_the_class(register_plugin, lazy_module):
    register_plugin(_plugin(kinid.LazyClass(f"{lazy_module}:Reg", name="lazy-reg")), name="lazy")
    assert lazy_module not in sys.modules
    assert regularizers().info("lazy-reg").default_weight == kinid.Regularizer.default_weight
    assert lazy_module in sys.modules


@pytest.mark.parametrize(
    ("path", "attrs", "error", "message"),
    [
        (
            "{m}:Reg",
            {"name": "lazy-reg", "description": "another"},
            PluginRegistrationError,
            "plugin 'lazy': regularizer 'lazy-reg' declares description = 'another', but the "
            "class has 'a regularizer imported when first used'",
        ),
        (
            "{m}:NotOne",
            {"name": "lazy-reg"},
            PluginRegistrationError,
            "plugin 'lazy': regularizer 'lazy-reg' (lazy_reg_module.NotOne) is not a subclass of "
            "kinid.Regularizer",
        ),
        (
            "{m}:Missing",
            {"name": "lazy-reg"},
            PluginImportError,
            "plugin 'lazy': regularizer 'lazy-reg': failed to import 'lazy_reg_module:Missing': "
            "AttributeError",
        ),
    ],
)
def test_a_lazy_class_is_checked_when_imported(
    register_plugin, lazy_module, path, attrs, error, message
):
    register_plugin(_plugin(kinid.LazyClass(path.format(m=lazy_module), **attrs)), name="lazy")
    with pytest.raises(error) as info:
        regularizers().get("lazy-reg")
    assert str(info.value).startswith(message)


@pytest.mark.parametrize(
    ("path", "attrs", "problem"),
    [
        ("no_colon", {"name": "x"}, "regularizer 'x' has path 'no_colon'; expected"),
        ("m:Reg", {"description": "d"}, "regularizer m:Reg declares no 'name'"),
    ],
)
def test_a_bad_lazy_class_is_refused_when_it_registers(register_plugin, path, attrs, problem):
    with pytest.raises(PluginRegistrationError) as info:
        register_plugin(_plugin(kinid.LazyClass(path, **attrs)), name="lazy")
    assert str(info.value).startswith(f"plugin 'lazy': {problem}")


@pytest.fixture
def fresh_builtins():
    """The built-in plugins loaded again: their lazy classes pending."""
    reset_plugin_manager()
    yield get_plugin_manager()
    reset_plugin_manager()


def test_every_builtin_lazy_class_matches_what_it_declares(fresh_builtins):
    pending = [
        (kind, name)
        for kind in KINDS
        for name in fresh_builtins.registries[kind.hook].names()
        if fresh_builtins.registries[kind.hook].pending(name) is not None
    ]
    assert {name for _, name in pending} >= {"revolute", "ball", "free", "mlp", "vae", "smooth"}
    for kind, name in pending:
        cls = fresh_builtins.registries[kind.hook].get(name)  # checked against the declaration
        assert kind.key_of(cls) == name


def test_reading_a_model_imports_no_joint_class_and_building_one_does(fresh_builtins):
    spec = read_spec(REPO / "models" / "hand.urdf")
    assert joint_types().pending("revolute") is not None
    assert joint_types().pending("fixed") is not None
    kinid.KinematicModel(spec)
    assert joint_types().pending("revolute") is None


def test_a_type_that_reads_its_element_says_so():
    from tests.universal_joint import UniversalJoint

    assert UniversalJoint.reads_element
    assert not joint_types().get("revolute").reads_element
    assert not kinid.JointType.reads_element
