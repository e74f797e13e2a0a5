"""Expanding a xacro file with the ``xacro`` package (ROS's own expander, from PyPI, no ROS).

:func:`expand_xacro` runs ``xacro`` as ``xacro FILE NAME:=VALUE...`` would, with three additions:

- ``$(find PKG)`` and ``${find('PKG')}`` resolve through
  :class:`kinid.model.formats.xacro_packages.PackageFinder` (ROS's own lookup needs a ROS
  installation); so do the ``package://`` URIs of the expansion's meshes, which must resolve;
- every element remembers the file and line it came from, so each error is one line naming the
  file and line at fault (``arm.xacro:12: <xacro:arm>: ...``), for a malformed file, a missing
  include, an unknown or missing macro parameter, an unknown package, an include loop;
- the expansion is bounded, like an MJCF's includes: at most :data:`MAX_INCLUDE_DEPTH` nested
  includes, :data:`MAX_INCLUDES` files read, :data:`MAX_MACRO_DEPTH` nested macro calls,
  :data:`MAX_NODES` XML nodes copied by macro calls, :data:`MAX_FILE_BYTES` per file.

``xacro`` keeps its state in module globals, so expansions take turns (a lock).
"""

from __future__ import annotations

import contextlib
import io
import threading
import xml.dom.minidom
from dataclasses import dataclass, field
from pathlib import Path
from xml.dom import expatbuilder
from xml.parsers.expat import ExpatError

from kinid.errors import ModelFileError
from kinid.model.formats.xacro_packages import PackageFinder

__all__ = [
    "Expansion",
    "expand_xacro",
    "MAX_INCLUDE_DEPTH",
    "MAX_INCLUDES",
    "MAX_MACRO_DEPTH",
    "MAX_NODES",
    "MAX_FILE_BYTES",
]

MAX_INCLUDE_DEPTH = 32
"""Most includes nested in one another."""
MAX_INCLUDES = 1000
"""Most files one expansion reads (an include bomb stops here)."""
MAX_MACRO_DEPTH = 100
"""Most macro calls nested in one another (a runaway recursion stops here)."""
MAX_NODES = 500_000
"""Most XML nodes macro calls and blocks may copy in one expansion."""
MAX_FILE_BYTES = 64 * 2**20
"""Largest file a xacro may include (64 MiB)."""

_LOCK = threading.Lock()
Location = tuple[str, int]


@dataclass
class Expansion:
    """What :func:`expand_xacro` made of a xacro file.

    Attributes:
        document: The expanded XML; every element's ``_kinid_loc`` is its ``(file, line)``.
        files: The top-level file and every file it included, in the order first read.
        args: Every argument's value: the given ones and the declared defaults.
        declared: The names of the arguments the files declare (``<xacro:arg>``).
        packages: The ROS packages found, name → folder.
    """

    document: xml.dom.minidom.Document
    files: list[str]
    args: dict[str, str]
    declared: set[str] = field(default_factory=set)
    packages: dict[str, str] = field(default_factory=dict)


class _Refused(Exception):
    """An expansion kinid stops (a loop, a bound); the message is the reason."""


class _LocatedElement(xml.dom.minidom.Element):
    """A parsed element whose copies (macro bodies, blocks) keep its file and line."""

    def cloneNode(self, deep):  # noqa: N802 - minidom's name
        """Copy as minidom does, then the locations; counts the copies against the bounds."""
        import xacro

        if len(xacro.macrostack or []) >= MAX_MACRO_DEPTH:
            raise _Refused(f"macro calls nested over {MAX_MACRO_DEPTH} deep (a runaway recursion?)")
        clone = super().cloneNode(deep)
        state = _STATE.get("expansion")
        pairs = [(self, clone)]
        while pairs:
            original, copy = pairs.pop()
            if state is not None:
                state["nodes"] += 1
                if state["nodes"] > MAX_NODES:
                    raise _Refused(f"macro calls copy over {MAX_NODES} XML nodes; refused")
            if hasattr(original, "_kinid_loc"):
                copy._kinid_loc = original._kinid_loc
                copy.__class__ = _LocatedElement
            pairs.extend(zip(original.childNodes, copy.childNodes, strict=True))
        return clone


_STATE: dict = {}


class _Builder(expatbuilder.ExpatBuilderNS):
    """minidom's builder, recording each element's line."""

    def __init__(self, filename: str) -> None:
        super().__init__()
        self._filename = filename

    def start_element_handler(self, name, attributes):
        """Build the element as minidom does and stamp its location."""
        super().start_element_handler(name, attributes)
        node = self.curNode
        node._kinid_loc = (self._filename, self._parser.CurrentLineNumber)
        node.__class__ = _LocatedElement


def _parse_file(filename: str) -> xml.dom.minidom.Document:
    """``xacro.parse`` for a file: bounded, located, an include loop refused."""
    import xacro

    state = _STATE["expansion"]
    path = Path(xacro.root_dir, filename)
    stack = [str(Path(f).resolve()) for f in (xacro.filestack or [])[:-1] if f]
    if str(path.resolve()) in stack:
        chain = " -> ".join(Path(f).name for f in [*stack, str(path)])
        raise _Refused(f"include loop: {chain}")
    if len(xacro.filestack or []) > MAX_INCLUDE_DEPTH:
        raise _Refused(f"includes nested over {MAX_INCLUDE_DEPTH} deep")
    state["files"] += 1
    if state["files"] > MAX_INCLUDES:
        raise _Refused(f"over {MAX_INCLUDES} files included (an include bomb?); refused")
    try:
        size = path.stat().st_size
        if size > MAX_FILE_BYTES:
            raise _Refused(
                f"{path} is {size / 2**20:.0f} MiB, over the {MAX_FILE_BYTES >> 20} "
                "MiB a xacro file may have"
            )
        data = path.read_bytes()
    except OSError as exc:
        xacro.filestack.pop()  # as xacro does: the error is the including file's
        # exc=OSError() lets xacro skip an optional include, as for its own reading
        message = f"cannot read included file {str(path)!r}: {exc.strerror}"
        raise xacro.XacroException(message, exc=OSError()) from None
    try:
        document = _Builder(str(path)).parseString(data)
    except ExpatError as exc:
        raise ModelFileError(
            f"malformed XML: {xml.parsers.expat.ErrorString(exc.code)}", path=path, line=exc.lineno
        ) from None
    state["read"].append(str(path))
    for arg in document.getElementsByTagName("xacro:arg"):
        state["declared"].add(arg.getAttribute("name"))
    return document


def _patched_parse(inp, filename=None):
    if inp is None:
        return _parse_file(filename)
    return _ORIGINAL["parse"](inp, filename)


_ORIGINAL: dict = {}


@contextlib.contextmanager
def _patched(finder: PackageFinder):
    """Run xacro with kinid's file reading and package lookup, for one expansion."""
    import xacro
    from xacro import substitution_args

    def find(name: str) -> str:
        return str(finder.find(name))

    saved = (xacro.parse, substitution_args._eval_find, substitution_args._eval_dict["find"])
    saved_root = xacro.root_dir
    _ORIGINAL["parse"] = saved[0]
    xacro.parse = _patched_parse
    substitution_args._eval_find = find
    substitution_args._eval_dict["find"] = find
    xacro.root_dir = "/"
    try:
        yield
    finally:
        xacro.parse, substitution_args._eval_find, substitution_args._eval_dict["find"] = saved
        xacro.root_dir = saved_root
        _STATE.pop("expansion", None)


def expand_xacro(path: str | Path, args: dict[str, str], finder: PackageFinder) -> Expansion:
    """Expand ``path`` with the arguments ``args`` (``NAME:=VALUE`` of xacro's command line).

    Raises:
        ModelFileError: One line naming the file and line: malformed XML, a missing include, an
            unknown macro or parameter, an undefined argument or property, an unknown package
            (of ``$(find)`` or of a ``package://`` mesh), an include loop, a bound exceeded.
    """
    import xacro

    path = Path(path).resolve()
    mappings = dict(args)
    with _LOCK, _patched(finder), contextlib.redirect_stderr(io.StringIO()):
        _STATE["expansion"] = {"nodes": 0, "files": 0, "read": [], "declared": set()}
        state = _STATE["expansion"]
        try:
            xacro.init_stacks(str(path))
            del xacro.all_includes[:]
            document = xacro.parse(None, str(path))
            xacro.process_doc(document, mappings=mappings, verbosity=0)
        except Exception as exc:  # noqa: BLE001 - xacro raises many kinds; each becomes one line
            raise _as_model_error(exc, path) from None
        _check_meshes(document, finder)
    return Expansion(
        document=document,
        files=list(dict.fromkeys(state["read"])),
        args=mappings,
        declared=state["declared"],
        packages=dict(finder.found),
    )


def _check_meshes(document, finder: PackageFinder) -> None:
    """Every ``package://`` URI of the expansion names a package that is found."""
    for element in document.getElementsByTagName("*"):
        uri = element.getAttribute("filename")
        if uri.startswith("package://"):
            try:
                finder.resolve_uri(uri)
            except ModelFileError as exc:
                file, line = getattr(element, "_kinid_loc", (None, None))
                element_text = f"<{element.tagName} filename={uri!r}>"
                raise ModelFileError(
                    exc.reason, path=file, line=line, element=element_text
                ) from None


def _causes(exc: BaseException):
    seen = set()
    while exc is not None and id(exc) not in seen:
        seen.add(id(exc))
        yield exc
        exc = getattr(exc, "exc", None) or exc.__cause__ or exc.__context__


def _located(exc: BaseException) -> tuple[Location | None, Location | None, str | None]:
    """Where ``exc`` happened: the innermost element, the innermost macro call, its name."""
    where = call = name = None
    for error in _causes(exc):
        tb = error.__traceback__
        while tb is not None:
            frame = tb.tb_frame
            if "xacro" in Path(frame.f_code.co_filename).parts:
                node = frame.f_locals.get("node", frame.f_locals.get("elt"))
                loc = getattr(node, "_kinid_loc", None)
                if loc is not None:
                    where = (loc, node.tagName)
                    if frame.f_code.co_name == "handle_macro_call":
                        call, name = loc, node.tagName
            tb = tb.tb_next
        if where is not None:
            break
    return (where[0] if where else None), call, (where[1] if where else name)


def _reason(exc: BaseException) -> str:
    """What went wrong, in one line (xacro's own message, its wrapped error's)."""
    from xacro.substitution_args import ArgException

    for error in _causes(exc):
        if isinstance(error, ArgException):
            name = str(error)
            return f"undefined argument {name!r} (give it with --xacro-arg {name}:=VALUE)"
        if isinstance(error, RecursionError):
            return "expansion nested too deeply (a runaway macro recursion?)"
        if isinstance(error, _Refused | ModelFileError):
            return getattr(error, "reason", None) or str(error)
    macros = getattr(exc, "macros", None) or []
    text = " ".join(str(exc).split()) or type(exc).__name__
    if macros and macros[0].body is not None:
        macro = macros[0]
        name = macro.body.getAttribute("name")
        if text.startswith("Invalid parameter"):
            known = ", ".join(p.lstrip("*") for p in macro.params) or "none"
            given = text.split(" ", 2)[2]
            return f"macro {name!r} has no parameter {given}; its parameters: {known}"
        text += f" (macro {name!r})"
    return text


def _as_model_error(exc: BaseException, top: Path) -> ModelFileError:
    for error in _causes(exc):
        if isinstance(error, ModelFileError) and error.path is not None:
            return error  # already located (malformed XML of a file)
    loc, call, tag = _located(exc)
    reason = _reason(exc)
    if call is not None and loc is not None and call != loc:
        reason += f", in the macro call at {Path(call[0]).name}:{call[1]}"
    if loc is None:
        return ModelFileError(reason, path=top)
    return ModelFileError(reason, path=loc[0], line=loc[1], element=f"<{tag}>" if tag else None)
