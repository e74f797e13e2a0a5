"""Numbers and orientations of MJCF elements, converted exactly as MuJoCo's compiler does.

An element may give its rotation as ``quat``, ``axisangle``, ``euler``, ``xyaxes`` or ``zaxis``
(at most one of them); sites and geoms may instead give ``fromto``. Angles follow
``<compiler angle=...>`` (MuJoCo's default is degrees) and Euler angles ``<compiler eulerseq=...>``:
a lowercase letter rotates about the moving (intrinsic) axis, an uppercase one about the fixed
(extrinsic) axis, and the sequence may mix both.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from kinid.errors import ModelFileError
from kinid.formatting import fmt_vec
from kinid.geometry import np_matrix_to_quat, np_quat_mul, np_quat_to_matrix

__all__ = [
    "Where",
    "Compiler",
    "ORIENTATION_ATTRS",
    "parse_floats",
    "orientation",
    "z_to_quat",
    "compose",
    "rotate",
    "placement",
    "geom_attrs",
    "inertial_attrs",
    "IDENTITY",
]

ORIENTATION_ATTRS = ("quat", "axisangle", "euler", "xyaxes", "zaxis")
"""The alternative rotation attributes; one element may use one of them."""

_EPS = 1e-14
IDENTITY = (np.zeros(3), np.array([1.0, 0.0, 0.0, 0.0]))
"""The identity pose ``(pos, quat)``."""
Pose = tuple[np.ndarray, np.ndarray]


@dataclass(frozen=True)
class Where:
    """Location of an XML element, for error messages."""

    path: Path
    """File the element is in (an included file for included elements)."""
    element: str
    """Short description such as ``<joint name="j1">``."""
    line: int | None
    """Line of the element in ``path``."""

    def error(self, reason: str, cls: type[ModelFileError] = ModelFileError) -> ModelFileError:
        """An error of class ``cls`` located at this element."""
        return cls(reason, path=self.path, element=self.element, line=self.line)

    def context(self) -> str:
        """``file:line: <element>`` for errors that take a context string."""
        line = f":{self.line}" if self.line is not None else ""
        return f"{self.path}{line}: {self.element}"


@dataclass(frozen=True)
class Compiler:
    """The ``<compiler>`` settings the reader uses."""

    degree: bool = True
    """True when angles are in degrees (``angle="degree"``, MuJoCo's default)."""
    eulerseq: str = "xyz"
    """Euler sequence, three letters of ``xyzXYZ``."""
    autolimits: bool = True
    """True when a given ``range`` makes a joint limited (MuJoCo's default)."""

    def updated(self, attrs: dict[str, str], where: Where) -> Compiler:
        """These settings changed by the attributes of a ``<compiler>`` element.

        Raises:
            ModelFileError: A bad ``angle``, ``eulerseq`` or ``autolimits`` value, or
                ``coordinate="global"`` (which MuJoCo no longer reads either).
        """
        coordinate = attrs.get("coordinate", "local")
        if coordinate != "local":
            raise where.error(
                f"coordinate={coordinate!r}: global coordinates are not supported (MuJoCo "
                "refuses them too; load and save the model in MuJoCo 2.3.3 or older to convert "
                "it to local coordinates)"
                if coordinate == "global"
                else f"coordinate={coordinate!r}; expected 'local'"
            )
        degree, seq, auto = self.degree, attrs.get("eulerseq", self.eulerseq), self.autolimits
        angle = attrs.get("angle")
        if angle is not None:
            if angle not in ("degree", "radian"):
                raise where.error(f"angle={angle!r}; expected 'degree' or 'radian'")
            degree = angle == "degree"
        if len(seq) != 3 or any(c not in "xyzXYZ" for c in seq):
            raise where.error(f"eulerseq={seq!r}; expected three letters of x, y, z, X, Y, Z")
        if "autolimits" in attrs:
            if attrs["autolimits"] not in ("true", "false"):
                raise where.error(f"autolimits={attrs['autolimits']!r}; expected 'true' or 'false'")
            auto = attrs["autolimits"] == "true"
        return Compiler(degree, seq, auto)

    def angle(self, value: float) -> float:
        """``value`` in radians."""
        return value * math.pi / 180.0 if self.degree else value


def parse_floats(text: str, n: int | None, name: str, where: Where) -> np.ndarray:
    """Parse a space-separated list of ``n`` numbers (any count when ``n`` is None).

    Raises:
        ModelFileError: A token is not a finite number or the count is wrong.
    """
    tokens = text.split()
    try:
        values = np.array([float(tok) for tok in tokens], dtype=np.float64)
    except ValueError:
        raise where.error(f"attribute {name}={text!r} is not a list of numbers") from None
    if not np.all(np.isfinite(values)):
        raise where.error(f"attribute {name}={text!r} holds a non-finite number")
    if n is not None and values.size != n:
        raise where.error(f"attribute {name}={text!r} must have {n} numbers; got {values.size}")
    return values


def _unit(vec: np.ndarray, name: str, where: Where) -> np.ndarray:
    norm = float(np.linalg.norm(vec))
    if norm < _EPS:
        raise where.error(f"attribute {name} has zero length")
    return vec / norm


def z_to_quat(vec: np.ndarray) -> np.ndarray:
    """Minimal rotation taking ``(0, 0, 1)`` to the direction ``vec`` (MuJoCo's ``z2quat``)."""
    vec = np.asarray(vec, dtype=np.float64)
    vec = vec / np.linalg.norm(vec)
    axis = np.cross([0.0, 0.0, 1.0], vec)
    s = float(np.linalg.norm(axis))
    axis = np.array([1.0, 0.0, 0.0]) if s < 1e-10 else axis / s
    angle = math.atan2(s, vec[2])
    return np.concatenate([[math.cos(angle / 2)], math.sin(angle / 2) * axis])


def _euler(values: np.ndarray, compiler: Compiler) -> np.ndarray:
    quat = np.array([1.0, 0.0, 0.0, 0.0])
    for angle, letter in zip(values, compiler.eulerseq, strict=False):
        half = compiler.angle(float(angle)) / 2
        rot = np.array([math.cos(half), 0.0, 0.0, 0.0])
        rot["xyz".index(letter.lower()) + 1] = math.sin(half)
        quat = np_quat_mul(quat, rot) if letter.islower() else np_quat_mul(rot, quat)
    return quat


def _xyaxes(values: np.ndarray, where: Where) -> np.ndarray:
    x = _unit(values[:3], "xyaxes (x axis)", where)
    y = values[3:] - np.dot(x, values[3:]) * x
    y = _unit(y, "xyaxes (y axis orthogonal to x)", where)
    z = np.cross(x, y)
    z = z / np.linalg.norm(z)
    return np_matrix_to_quat(np.column_stack([x, y, z]))


def orientation(
    attrs: dict[str, str], compiler: Compiler, where: Where, fallback: dict[str, str] | None = None
) -> np.ndarray | None:
    """The unit quaternion an element's rotation attributes describe, or None when it has none.

    Args:
        attrs: The element's own attributes.
        compiler: Angle unit and Euler sequence.
        where: The element, for errors.
        fallback: Attributes from the element's default class, used when ``attrs`` has no
            rotation attribute (an element's own rotation replaces its class's).

    Raises:
        ModelFileError: Several rotation attributes, bad numbers, a zero-length axis.
    """
    given = [name for name in ORIENTATION_ATTRS if name in attrs]
    if not given and fallback is not None:
        return orientation(fallback, compiler, where)
    if not given:
        return None
    if len(given) > 1:
        raise where.error(
            "more than one orientation attribute ("
            + ", ".join(given)
            + "); use one of "
            + ", ".join(ORIENTATION_ATTRS)
        )
    name = given[0]
    text = attrs[name]
    if name == "quat":
        values = parse_floats(text, 4, name, where)
        return _unit(values, name, where)
    if name == "axisangle":
        values = parse_floats(text, 4, name, where)
        axis = _unit(values[:3], "axisangle (axis)", where)
        half = compiler.angle(float(values[3])) / 2
        return np.concatenate([[math.cos(half)], math.sin(half) * axis])
    if name == "euler":
        return _euler(parse_floats(text, 3, name, where), compiler)
    if name == "xyaxes":
        return _xyaxes(parse_floats(text, 6, name, where), where)
    return z_to_quat(_unit(parse_floats(text, 3, name, where), name, where))


def rotate(quat: np.ndarray, vec: np.ndarray) -> np.ndarray:
    """``vec`` rotated by the unit quaternion ``quat``."""
    return np_quat_to_matrix(quat) @ np.asarray(vec, dtype=np.float64)


def compose(
    pos_a: np.ndarray, quat_a: np.ndarray, pos_b: np.ndarray, quat_b: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """The pose ``a · b`` of two (pos, quat) poses."""
    quat = np_quat_mul(quat_a, quat_b)
    return pos_a + rotate(quat_a, pos_b), quat / np.linalg.norm(quat)


def placement(own: dict, default: dict, compiler: Compiler, where: Where, frame: Pose) -> Pose:
    """Pose of a site or geom in its body's frame.

    Args:
        own: The element's own attributes (without ``class``).
        default: Its class's attributes.
        compiler: Angle settings.
        where: The element, for errors.
        frame: Pose of the enclosing ``<frame>`` elements in the body frame.
    """
    merged = {**default, **own}
    if "fromto" in merged:
        ends = parse_floats(merged["fromto"], 6, "fromto", where)
        if np.linalg.norm(ends[3:] - ends[:3]) < _EPS:
            raise where.error("attribute fromto has zero length")
        # MuJoCo turns +z towards the *from* end
        pos, quat = (ends[:3] + ends[3:]) / 2, z_to_quat(ends[:3] - ends[3:])
    else:
        pos = parse_floats(merged.get("pos", "0 0 0"), 3, "pos", where)
        quat = orientation(own, compiler, where, fallback=default)
        quat = IDENTITY[1] if quat is None else quat
    return compose(*frame, pos, quat)


def geom_attrs(own: dict, default: dict, compiler: Compiler, where: Where, frame: Pose) -> dict:
    """A geom's attributes after defaults; ``pos``/``quat`` (or ``fromto``) in the body frame."""
    merged = {**default, **own}
    pos, quat = placement(own, default, compiler, where, frame)
    out = {k: v for k, v in merged.items() if k not in ("pos", "fromto", *ORIENTATION_ATTRS)}
    if "fromto" in merged:
        ends = parse_floats(merged["fromto"], 6, "fromto", where)
        ends = np.concatenate([frame[0] + rotate(frame[1], e) for e in (ends[:3], ends[3:])])
        out["fromto"] = fmt_vec(ends)
    else:
        out["pos"], out["quat"] = fmt_vec(pos), fmt_vec(quat)
    return out


def inertial_attrs(own: dict, compiler: Compiler, where: Where, frame: Pose) -> dict:
    """``<inertial>`` attributes; ``pos`` and ``quat`` (unless ``fullinertia``) in the body."""
    out = {k: v for k, v in own.items() if k not in ("pos", *ORIENTATION_ATTRS)}
    pos = parse_floats(own.get("pos", "0 0 0"), 3, "pos", where)
    quat = orientation(own, compiler, where)
    pos, quat = compose(*frame, pos, IDENTITY[1] if quat is None else quat)
    out["pos"] = fmt_vec(pos)
    if "fullinertia" not in own:
        out["quat"] = fmt_vec(quat)
    return out
