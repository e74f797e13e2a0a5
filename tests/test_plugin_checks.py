"""Plugins are checked when they register, refused with one line naming them, and loaded once."""

from __future__ import annotations

import json
import textwrap
from pathlib import Path

import click
import pytest
from click.testing import CliRunner

import kinid
from kinid.cli.main import cli
from kinid.errors import (
    PluginImportError,
    PluginRegistrationError,
    PluginsUnavailableError,
)
from kinid.plugins.manager import (
    encoders,
    get_plugin_manager,
    joint_types,
    load_plugins,
    model_formats,
    plugin_commands,
    recording_formats,
    regularizers,
    reset_plugin_manager,
)

from .conftest import REPO

MODEL = REPO / "models" / "knee_1dof.urdf"


def make_plugin(**hooks):
    """A throwaway plugin object: ``hook_name=[classes]`` registers the classes through it."""

    class Plugin:
        pass

    for hook, classes in hooks.items():

        def impl(register, classes=tuple(classes)):
            for cls in classes:
                register(cls)

        impl.__name__ = hook
        setattr(Plugin, hook, staticmethod(kinid.hookimpl(impl)))
    return Plugin()


def _revolute():
    return joint_types().get("revolute")


# --- refusals ------------------------------------------------------------------------------


def test_incomplete_joint_type_is_refused_naming_the_plugin_and_the_missing_methods(
    register_plugin,
):
    class Half(kinid.JointType):
        type_name = "half"
        ndof = 1

        def transform(self, q):
            raise NotImplementedError

    with pytest.raises(PluginRegistrationError) as info:
        register_plugin(make_plugin(register_joint_types=[Half]), name="half")
    assert str(info.value) == (
        "plugin 'half': joint type 'half' does not implement to_mjcf, to_spec, to_urdf"
    )
    assert info.value.plugin == "half"
    assert "half" not in joint_types()
    assert not get_plugin_manager().has_plugin("half")


def test_dof_suffixes_must_match_ndof(register_plugin):
    class ThreeDof(_revolute()):
        type_name = "three"
        aliases = ()
        mjcf_types = ()
        urdf_types = ()
        ndof = 3
        dof_suffixes = (".a", ".b")

    with pytest.raises(PluginRegistrationError) as info:
        register_plugin(make_plugin(register_joint_types=[ThreeDof]), name="three")
    assert str(info.value) == (
        "plugin 'three': joint type 'three' has 2 dof_suffixes ('.a', '.b') for ndof = 3"
    )


def test_a_joint_with_lines_must_let_the_stages_edit_them(register_plugin):
    revolute = _revolute()

    class ReadOnlyLines(revolute):
        type_name = "read-only-lines"
        aliases = ()
        mjcf_types = ()
        urdf_types = ()
        set_line = kinid.JointType.set_line
        flip_sense = kinid.JointType.flip_sense

    with pytest.raises(PluginRegistrationError) as info:
        register_plugin(make_plugin(register_joint_types=[ReadOnlyLines]), name="ro")
    assert str(info.value) == (
        "plugin 'ro': joint type 'read-only-lines' implements lines() but not set_line, "
        "flip_sense (the stages edit its lines)"
    )


def test_floating_and_zero_dof_joints_need_no_suffixes():
    registry = joint_types()
    assert registry.get("free").floating and len(registry.get("free").dof_suffixes) == 6
    assert registry.get("fixed").ndof == 0 and registry.get("fixed").dof_suffixes == ()


@pytest.mark.parametrize(
    "hook, base, key",
    [
        ("register_joint_types", kinid.JointType, "type_name"),
        ("register_encoders", kinid.Encoder, "name"),
        ("register_regularizers", kinid.Regularizer, "name"),
        ("register_recording_formats", kinid.RecordingFormat, "name"),
        ("register_model_formats", kinid.ModelFormat, "name"),
    ],
)
def test_a_class_without_a_name_is_refused(register_plugin, hook, base, key):
    nameless = type("Nameless", (base,), {"__module__": "throwaway"})
    with pytest.raises(PluginRegistrationError) as info:
        register_plugin(make_plugin(**{hook: [nameless]}), name="nameless")
    message = str(info.value)
    assert message.startswith("plugin 'nameless': ")
    assert f"throwaway.Nameless has no {key!r}" in message
    assert "\n" not in message


@pytest.mark.parametrize(
    "hook, kind, base",
    [
        ("register_joint_types", "joint type", "JointType"),
        ("register_encoders", "encoder", "Encoder"),
        ("register_regularizers", "regularizer", "Regularizer"),
        ("register_recording_formats", "recording format", "RecordingFormat"),
        ("register_model_formats", "model format", "ModelFormat"),
    ],
)
def test_a_class_of_the_wrong_base_is_refused(register_plugin, hook, kind, base):
    plain = type("Plain", (), {"name": "plain", "type_name": "plain", "__module__": "throwaway"})
    with pytest.raises(PluginRegistrationError) as info:
        register_plugin(make_plugin(**{hook: [plain]}), name="wrong-base")
    assert str(info.value) == (
        f"plugin 'wrong-base': {kind} 'plain' (throwaway.Plain) is not a subclass of kinid.{base}"
    )


def test_a_non_class_is_refused(register_plugin):
    with pytest.raises(PluginRegistrationError, match=r"^plugin 'x': encoder 42 is not a class"):
        register_plugin(make_plugin(register_encoders=[42]), name="x")


def test_duplicate_blames_the_later_plugin_and_names_both(register_plugin):
    class Vae(kinid.Regularizer):
        name = "vae"

    with pytest.raises(PluginRegistrationError) as info:
        register_plugin(make_plugin(register_regularizers=[Vae]), name="dupreg")
    assert str(info.value) == (
        "plugin 'dupreg': regularizer 'vae' is already registered by built-in plugin "
        "kinid_plugins.regularizers"
    )
    assert regularizers().origin("vae") == "kinid_plugins.regularizers"  # untouched


def test_duplicate_alias_is_refused(register_plugin):
    class Hinge2(_revolute()):
        type_name = "hinge2"
        aliases = ("hinge",)

    with pytest.raises(PluginRegistrationError, match="joint type 'hinge' is already registered"):
        register_plugin(make_plugin(register_joint_types=[Hinge2]), name="hinge2")


def test_duplicate_between_two_throwaway_plugins_blames_the_second(register_plugin):
    class First(kinid.Regularizer):
        name = "same"

    class Second(kinid.Regularizer):
        name = "same"

    register_plugin(make_plugin(register_regularizers=[First]), name="first")
    with pytest.raises(PluginRegistrationError) as info:
        register_plugin(make_plugin(register_regularizers=[Second]), name="second")
    assert str(info.value) == (
        "plugin 'second': regularizer 'same' is already registered by plugin 'first'"
    )
    assert regularizers().get("same") is First


def test_a_refused_plugin_registers_nothing(register_plugin):
    class Good(kinid.Regularizer):
        name = "good-one"

    class Bad(kinid.Regularizer):
        pass

    with pytest.raises(PluginRegistrationError):
        register_plugin(make_plugin(register_regularizers=[Good, Bad]), name="mixed")
    assert "good-one" not in regularizers()


def test_misspelled_hook_names_the_plugin_and_suggests_the_nearest(register_plugin):
    class Reg(kinid.Regularizer):
        name = "typo-reg"

    with pytest.raises(PluginRegistrationError) as info:
        register_plugin(make_plugin(register_regularizer=[Reg]), name="typo")
    assert str(info.value) == (
        "plugin 'typo': implements hook 'register_regularizer', which does not exist; "
        "did you mean 'register_regularizers'?"
    )


def test_a_hook_that_raises_names_the_plugin(register_plugin):
    class Raising:
        @kinid.hookimpl
        def register_encoders(self, register):
            raise RuntimeError("boom")

    with pytest.raises(PluginRegistrationError) as info:
        register_plugin(Raising(), name="raising")
    assert str(info.value) == (
        "plugin 'raising': its register_encoders hook raised RuntimeError: boom"
    )


def test_a_valid_plugin_registers_every_kind_and_unregisters_cleanly():
    class Jt(_revolute()):
        type_name = "throwaway-joint"
        aliases = ("tj",)
        mjcf_types = ()
        urdf_types = ()

    class Enc(kinid.Encoder):
        name = "throwaway-enc"

        def forward(self, batch):
            raise NotImplementedError

    class Rec(kinid.RecordingFormat):
        name = "throwaway-rec"
        suffixes = (".thr",)

        def read(self, path, *, allow_pickle, units):
            raise NotImplementedError

    class Mod(kinid.ModelFormat):
        name = "throwaway-model"

        def read(self, path):
            raise NotImplementedError

    class EveryKind:
        @kinid.hookimpl
        def register_joint_types(self, register):
            register(Jt)

        @kinid.hookimpl
        def register_encoders(self, register):
            register(Enc)

        @kinid.hookimpl
        def register_recording_formats(self, register):
            register(Rec)

        @kinid.hookimpl
        def register_model_formats(self, register):
            register(Mod)

    plugin = EveryKind()
    pm = get_plugin_manager()
    pm.register(plugin, name="every-kind")
    try:
        assert joint_types().get("tj") is Jt and joint_types().origin("tj") == "every-kind"
        assert encoders().get("throwaway-enc") is Enc
        assert recording_formats().get("throwaway-rec") is Rec
        assert model_formats().get("throwaway-model") is Mod
    finally:
        pm.unregister(plugin)
    for registry, name in [
        (joint_types(), "tj"),
        (joint_types(), "throwaway-joint"),
        (encoders(), "throwaway-enc"),
        (recording_formats(), "throwaway-rec"),
        (model_formats(), "throwaway-model"),
    ]:
        assert name not in registry


def test_format_suffixes_must_be_lower_case_with_a_dot(register_plugin):
    class Rec(kinid.RecordingFormat):
        name = "badsuffix"
        suffixes = ("CSV",)

        def read(self, path, *, allow_pickle, units):
            raise NotImplementedError

    with pytest.raises(PluginRegistrationError, match="recording format 'badsuffix' has suffixes"):
        register_plugin(make_plugin(register_recording_formats=[Rec]), name="badsuffix")


# --- built once ----------------------------------------------------------------------------


def test_registration_hooks_run_once_per_plugin(register_plugin):
    calls = {"regularizers": 0, "commands": 0}

    class Reg(kinid.Regularizer):
        name = "counted"

    class Counting:
        @kinid.hookimpl
        def register_regularizers(self, register):
            calls["regularizers"] += 1
            register(Reg)

        @kinid.hookimpl
        def register_commands(self, cli):
            calls["commands"] += 1

            @cli.command()
            def counted():
                """Say hello."""
                click.echo("counted ran")

    register_plugin(Counting(), name="counting")
    for _ in range(3):
        assert regularizers().get("counted") is Reg
        encoders(), joint_types()
    runner = CliRunner()
    for _ in range(2):
        assert runner.invoke(cli, ["--help"]).exit_code == 0
        ran = runner.invoke(cli, ["counted"])
        assert ran.exit_code == 0 and ran.output == "counted ran\n"
    assert plugin_commands()["counted"].name == "counted"
    assert calls == {"regularizers": 1, "commands": 1}


def test_plugin_command_names_must_be_unique(register_plugin):
    def commands(cli):
        @cli.command()
        def twin():
            """A twin."""

    class A:
        register_commands = staticmethod(kinid.hookimpl(commands))

    class B:
        register_commands = staticmethod(kinid.hookimpl(commands))

    register_plugin(A(), name="twin-a")
    with pytest.raises(
        PluginRegistrationError,
        match="^plugin 'twin-b': command 'twin' is already registered by plugin 'twin-a'$",
    ):
        register_plugin(B(), name="twin-b")


def test_a_plugin_command_named_like_a_builtin_is_said_to_be_unused(register_plugin):
    def commands(cli):
        @cli.command(name="data")
        def shadow():
            """Would replace kinid data."""
            raise AssertionError("the built-in command must run")

    class Shadow:
        register_commands = staticmethod(kinid.hookimpl(commands))

    register_plugin(Shadow(), name="shadow")
    result = CliRunner().invoke(cli, ["data", str(REPO / "models" / "hand_demo.npz")])
    assert result.exit_code == 0, result.output
    assert result.stderr == (
        "kinid: warning: plugin 'shadow' adds a command 'data', which is kinid's own; "
        "the plugin's is not used\n"
    )


# --- loading from entry points -------------------------------------------------------------


def _fake_distribution(root: Path, name: str, module_source: str, dist: str | None = None) -> None:
    """An installed-looking distribution (dist-info with an entry point) under ``root``."""
    dist = dist or name
    (root / f"{name}.py").write_text(textwrap.dedent(module_source))
    info = root / f"{dist.replace('-', '_')}-1.2.3.dist-info"
    info.mkdir()
    (info / "METADATA").write_text(
        f"Metadata-Version: 2.1\nName: {dist}\nVersion: 1.2.3\nSummary: fake {name} plugin\n"
    )
    (info / "entry_points.txt").write_text(f"[kinid]\n{name} = {name}\n")


@pytest.fixture
def fresh(monkeypatch, tmp_path):
    """Plugins reloaded from scratch with ``tmp_path`` importable; restored afterwards."""
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.delenv("KINID_DISABLE_PLUGINS", raising=False)
    monkeypatch.delenv("KINID_LOAD_PLUGINS", raising=False)
    reset_plugin_manager()
    yield tmp_path
    reset_plugin_manager()


COUNTED = """
import kinid

CALLS = []

class Reg(kinid.Regularizer):
    name = "ep-counted"

@kinid.hookimpl
def register_regularizers(register):
    CALLS.append(1)
    register(Reg)
"""


def test_registries_are_built_once_per_process(fresh):
    _fake_distribution(fresh, "kinid_counted", COUNTED)
    for _ in range(3):
        assert "ep-counted" in regularizers()
        joint_types(), encoders(), recording_formats(), model_formats()
    import kinid_counted

    assert kinid_counted.CALLS == [1]
    assert get_plugin_manager() is get_plugin_manager()
    reset_plugin_manager()
    assert "ep-counted" in regularizers()
    assert kinid_counted.CALLS == [1, 1]  # reset loads again


DUPLICATE = """
import kinid

class Vae(kinid.Regularizer):
    name = "vae"

@kinid.hookimpl
def register_regularizers(register):
    register(Vae)
"""


def test_entry_point_duplicate_names_plugin_and_distribution(fresh):
    _fake_distribution(fresh, "dupreg", DUPLICATE, dist="kinid-dupreg")
    with pytest.raises(PluginsUnavailableError) as info:
        regularizers()
    assert str(info.value).splitlines() == [
        "plugin 'dupreg' (distribution kinid-dupreg 1.2.3): regularizer 'vae' is already "
        "registered by built-in plugin kinid_plugins.regularizers",
        "to skip it, set KINID_DISABLE_PLUGINS=dupreg",
    ]
    assert isinstance(info.value.failures[0], PluginRegistrationError)


def test_entry_point_typo_is_refused_with_a_suggestion(fresh):
    _fake_distribution(
        fresh,
        "kinid_typo",
        """
        import kinid

        @kinid.hookimpl
        def register_joint_typez(register):
            pass
        """,
    )
    with pytest.raises(PluginsUnavailableError) as info:
        get_plugin_manager()
    assert str(info.value).splitlines()[0] == (
        "plugin 'kinid_typo' (distribution kinid_typo 1.2.3): implements hook "
        "'register_joint_typez', which does not exist; did you mean 'register_joint_types'?"
    )


def _write_broken(root: Path) -> None:
    _fake_distribution(root, "kinid_broken", "raise RuntimeError('boom')\n")


def test_import_failure_names_the_plugin_and_the_switch_that_skips_it(fresh):
    _write_broken(fresh)
    with pytest.raises(PluginsUnavailableError) as info:
        joint_types()
    assert str(info.value).splitlines() == [
        "plugin 'kinid_broken' (distribution kinid_broken 1.2.3): failed to import "
        "'kinid_broken': RuntimeError: boom",
        "to skip it, set KINID_DISABLE_PLUGINS=kinid_broken",
    ]
    assert isinstance(info.value.failures[0], PluginImportError)
    assert info.value.disable == "kinid_broken"


def test_the_skip_line_keeps_plugins_already_disabled(fresh, monkeypatch):
    _write_broken(fresh)
    monkeypatch.setenv("KINID_DISABLE_PLUGINS", "kinid_plugins.ball")
    with pytest.raises(PluginsUnavailableError) as info:
        joint_types()
    assert info.value.disable == "kinid_plugins.ball,kinid_broken"


def test_commands_that_need_no_plugins_run_with_a_broken_plugin(fresh, monkeypatch):
    _write_broken(fresh)
    runner = CliRunner()
    version = runner.invoke(cli, ["--version"])
    assert version.exit_code == 0 and kinid.__version__ in version.output
    helped = runner.invoke(cli, ["--help"])
    assert helped.exit_code == 0 and "identify" in helped.stdout
    assert "plugin 'kinid_broken'" in helped.stderr  # a warning, not a failure

    listed = runner.invoke(cli, ["plugins"])
    assert listed.exit_code == 0
    assert "failed to load:" in listed.stdout
    assert "plugin 'kinid_broken' (distribution kinid_broken 1.2.3): failed to import" in (
        listed.stdout
    )
    assert "to skip it, set KINID_DISABLE_PLUGINS=kinid_broken" in listed.stdout
    as_json = json.loads(runner.invoke(cli, ["plugins", "--json"]).stdout)
    assert as_json["failures"][0]["plugin"] == "kinid_broken"
    assert as_json["disable"] == "kinid_broken"

    shown = runner.invoke(cli, ["show", str(MODEL)])  # needs joint types: refuses clearly
    assert shown.exit_code == 1 and "Traceback" not in shown.output
    assert "failed to import 'kinid_broken'" in shown.stderr
    assert "KINID_DISABLE_PLUGINS=kinid_broken" in shown.stderr

    monkeypatch.setenv("KINID_DISABLE_PLUGINS", "kinid_broken")
    reset_plugin_manager()
    skipped = runner.invoke(cli, ["show", str(MODEL)])
    assert skipped.exit_code == 0, skipped.output
    assert skipped.stderr == ""


@pytest.mark.parametrize("var", ["KINID_DISABLE_PLUGINS", "KINID_LOAD_PLUGINS"])
def test_an_unknown_name_in_a_switch_is_reported(fresh, monkeypatch, var):
    _fake_distribution(fresh, "kinid_counted", COUNTED)
    monkeypatch.setenv(var, "ball")
    assert "revolute" in joint_types()  # a name that is no plugin's blocks nothing
    [message] = load_plugins().notices
    assert message.startswith(f"{var}: unknown plugin 'ball'; available: ")
    assert "kinid_counted" in message
    assert ("kinid_plugins.ball" in message) == (var == "KINID_DISABLE_PLUGINS")
    if var == "KINID_DISABLE_PLUGINS":
        assert message.endswith("; did you mean 'kinid_plugins.ball'?")
    assert load_plugins().has_plugin("kinid_plugins.ball")
    shown = CliRunner().invoke(cli, ["show", str(MODEL)])
    assert shown.exit_code == 0, shown.output
    assert shown.stderr.startswith(f"kinid: warning: {var}: unknown plugin 'ball'")


def test_builtins_are_disabled_by_the_name_kinid_plugins_shows(fresh, monkeypatch):
    names = {p["name"] for p in _listing(["--all"])["plugins"]}
    assert "kinid_plugins.ball" in names
    monkeypatch.setenv("KINID_DISABLE_PLUGINS", "kinid_plugins.ball")
    reset_plugin_manager()
    assert "ball" not in joint_types() and "revolute" in joint_types()
    assert "kinid_plugins.ball" not in {p["name"] for p in _listing(["--all"])["plugins"]}


# --- kinid plugins -------------------------------------------------------------------------


def _listing(args):
    result = CliRunner().invoke(cli, ["plugins", "--json", *args])
    assert result.exit_code == 0, result.output
    return json.loads(result.stdout)


def test_plugins_all_lists_what_builtins_register_by_the_names_users_type():
    result = CliRunner().invoke(cli, ["plugins", "--all"])
    assert result.exit_code == 0, result.output
    lines = [line.strip() for line in result.stdout.splitlines()]
    assert any(line.startswith("kinid_plugins.revolute ") for line in lines)
    assert f"kinid_plugins.revolute {kinid.__version__} (built-in)" in lines
    assert "hooks: register_joint_types" in lines
    revolute = next(line for line in lines if line.startswith("joint revolute"))
    assert "(aliases continuous, hinge)" in revolute
    assert revolute.endswith(joint_types().get("revolute").description)
    assert any(line.startswith("regularizer ae ") for line in lines)
    assert any(line.startswith("encoder mlp ") for line in lines)
    for line in lines:
        assert not line.startswith("joint ") or "(no description)" not in line


def test_plugins_without_all_hides_builtins():
    result = CliRunner().invoke(cli, ["plugins"])
    assert result.exit_code == 0
    assert "kinid_plugins." not in result.stdout
    assert _listing([])["plugins"] == []


def test_plugins_lists_a_third_party_plugin_with_its_kinds_and_commands(register_plugin):
    class Enc(kinid.Encoder):
        name = "listed-enc"
        description = "an encoder for the listing"

        def forward(self, batch):
            raise NotImplementedError

    class Reg(kinid.Regularizer):
        name = "listed-reg"  # no description

    class Listed:
        @kinid.hookimpl
        def register_encoders(self, register):
            register(Enc)

        @kinid.hookimpl
        def register_regularizers(self, register):
            register(Reg)

        @kinid.hookimpl
        def register_commands(self, cli):
            @cli.command()
            def hello():
                """Print a greeting."""

    register_plugin(Listed(), name="listed")
    text = CliRunner().invoke(cli, ["plugins"]).stdout
    lines = [" ".join(line.split()) for line in text.splitlines()]
    assert lines == [
        "listed ? (third-party)",
        "hooks: register_commands, register_encoders, register_regularizers",
        "encoder listed-enc an encoder for the listing",
        "regularizer listed-reg (no description)",
        "command hello Print a greeting.",
    ]

    data = _listing([])
    assert [p["name"] for p in data["plugins"]] == ["listed"]
    entry = data["plugins"][0]
    assert entry["builtin"] is False
    assert entry["provides"] == [
        {
            "label": "encoder",
            "name": "listed-enc",
            "aliases": [],
            "description": "an encoder for the listing",
        },
        {"label": "regularizer", "name": "listed-reg", "aliases": [], "description": None},
        {"label": "command", "name": "hello", "aliases": [], "description": "Print a greeting."},
    ]
    everything = _listing(["--all"])
    assert everything["plugins"][0]["name"] == "listed"  # third-party first
    revolute = next(p for p in everything["plugins"] if p["name"] == "kinid_plugins.revolute")
    assert revolute["builtin"] is True and revolute["version"] == kinid.__version__
    assert {"label": "joint", "name": "revolute"}.items() <= revolute["provides"][0].items()


def test_plugins_shows_the_distribution_of_an_entry_point_plugin(fresh):
    _fake_distribution(fresh, "kinid_counted", COUNTED, dist="kinid-counted")
    text = CliRunner().invoke(cli, ["plugins"]).stdout
    lines = [" ".join(line.split()) for line in text.splitlines()]
    assert lines[:3] == [
        "kinid_counted 1.2.3 (distribution kinid-counted)",
        "fake kinid_counted plugin",
        "hooks: register_regularizers",
    ]
    assert "regularizer ep-counted (no description)" in lines


def test_two_distributions_with_one_plugin_name_blame_the_later(fresh):
    for dist, module in [("kinid-first", "clash_first"), ("kinid-second", "clash_second")]:
        (fresh / f"{module}.py").write_text("")
        info = fresh / f"{dist.replace('-', '_')}-1.0.dist-info"
        info.mkdir()
        (info / "METADATA").write_text(f"Metadata-Version: 2.1\nName: {dist}\nVersion: 1.0\n")
        (info / "entry_points.txt").write_text(f"[kinid]\nclash = {module}\n")
    with pytest.raises(PluginsUnavailableError) as info:
        get_plugin_manager()
    (failure,) = info.value.failures
    loaded = load_plugins().sources["clash"].distribution
    later = "kinid-second" if loaded == "kinid-first" else "kinid-first"
    assert str(failure) == (
        f"plugin 'clash' (distribution {later} 1.0): the name is already taken by plugin "
        f"'clash' (distribution {loaded} 1.0)"
    )
