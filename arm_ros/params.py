"""Parameter schemas, as generate_parameter_library has them for ros2_controllers: one table per
node (name, type, default, unit, description, range or choices, read-only or changeable at run
time), from which the declaration with a full ParameterDescriptor (``arm_ros.node``), the
validation at start and on every set, the orchestrator's defaults and pre-checks, the
``config/gains.yaml`` check and the README's parameter tables all come. ROS-free.

The schemas themselves live beside each node's core (``arm_sim.parameters``,
``arm_control.parameters``, ``arm_planner.parameters``).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

KINDS = ("bool", "int", "float", "str", "float[]", "str[]")


class ParameterError(ValueError):
    """A parameter value is invalid; the message starts with the parameter's name."""


@dataclass(frozen=True)
class Param:
    """One parameter.

    kind: bool | int | float | str | float[] | str[]; default: its value (a list for arrays;
    a per-joint array's default is for the default arm's six joints). unit: SI, shown by
    ``ros2 param describe`` with the description. low / high: inclusive numeric range of the
    value or of every item (``low_open``: strictly above ``low``); finite unless ``allow_inf``.
    choices: the allowed strings. runtime: may be changed through the parameter service
    (otherwise read-only). per_joint: an array with one item per joint of the model.
    """

    name: str
    kind: str
    default: Any
    description: str
    unit: str = ""
    low: float | None = None
    high: float | None = None
    low_open: bool = False
    allow_inf: bool = False
    choices: tuple[str, ...] = ()
    runtime: bool = False
    per_joint: bool = False
    length: int | None = None  # a fixed array length (a wrench: 6)
    noun: str = ""    # what one item is called in errors ("a gain"), with its plural
    plural: str = ""
    nonblank: bool = False  # strings must not be blank (node names)
    loop: bool = False
    follows: str = ""

    def __post_init__(self):
        if self.kind not in KINDS:
            raise ValueError(f"{self.name}: unknown kind {self.kind!r}")
        self.check(self.default)  # a schema's own default must pass its own check

    @property
    def read_only(self) -> bool:
        return not self.runtime

    @property
    def is_array(self) -> bool:
        return self.kind.endswith("[]")

    def range_text(self) -> str:
        """The range as the README and the descriptor's constraints say it."""
        if self.choices:
            return " | ".join(self.choices)
        if self.low is None and self.high is None:
            return ""
        low = "-inf" if self.low is None else f"{self.low:g}"
        high = "inf" if self.high is None else f"{self.high:g}"
        return f"{'(' if self.low_open else '['}{low}, {high}]"

    def _nouns(self, generic: bool = False) -> tuple[str, str]:
        if self.noun and not generic:
            return self.noun, self.plural
        return {"bool": ("true or false", "booleans"), "int": ("an integer", "integers"),
                "float": ("a number", "numbers"), "str": ("a string", "strings")}[
            self.kind.rstrip("[]")]

    def item_expected(self) -> str:
        """What one valid value (or array item) is, in words."""
        if self.choices:
            return f"one of {list(self.choices)}"
        text = self._nouns()[0]
        if self.low is not None:
            text += f" {'>' if self.low_open else '>='} {self.low:g}"
        if self.high is not None:
            text += f"{' and' if self.low is not None else ''} <= {self.high:g}"
        if self.unit and self.kind in ("float", "int", "float[]"):
            text += f" {self.unit}"
        return text

    def expected(self, n: int | None = None) -> str:
        """What a valid value is, in words: the tail of every error message."""
        if not self.is_array:
            return self.item_expected()
        length = n if self.per_joint else self.length
        count = f"{length} " if length is not None else ""
        return f"a list of {count}{self._nouns(generic=True)[1]}"

    def check(self, value, n: int | None = None):
        """The value, normalised (an int for a float becomes a float, a tuple a list), or
        ParameterError naming the parameter and what was expected. ``n``: the model's joints,
        for a per-joint array (an empty one stays allowed where the default is empty)."""
        scalar = self.kind.rstrip("[]")
        if not self.is_array:
            return self._item(scalar, value, self.name)
        if not isinstance(value, (list, tuple)):
            raise ParameterError(f"{self.name}: expected {self.expected(n)}, got {value!r}")
        if scalar == "float" and not all(
                isinstance(x, (int, float)) and not isinstance(x, bool) and not math.isnan(x)
                and (self.allow_inf or not math.isinf(x)) for x in value):
            finite = [x for x in value if isinstance(x, (int, float)) and not isinstance(x, bool)]
            if len(finite) == len(value):  # numbers, but not all finite
                raise ParameterError(f"{self.name}: expected finite {self.plural or 'values'}, "
                                     f"got {list(value)!r}")
        try:
            items = [self._item(scalar, x, f"{self.name}[{i}]") for i, x in enumerate(value)]
        except ParameterError:
            if scalar != "str":
                raise
            raise ParameterError(f"{self.name}: expected {self._nouns()[1]}, got {value!r}") \
                from None
        length = n if self.per_joint else self.length
        if length is not None and len(items) != length and (items or self.default):
            each = " (one per joint)" if self.per_joint else ""
            raise ParameterError(f"{self.name}: expected {length} {self.plural or 'values'}"
                                 f"{each}, got {len(items)}")
        return items

    def _item(self, scalar: str, x, where: str):
        expected = self.item_expected()
        if scalar == "bool":
            ok = isinstance(x, bool)
        elif scalar == "str":
            ok = isinstance(x, str) and (not self.choices or x in self.choices) and (
                not self.nonblank or bool(x.strip()))
        elif isinstance(x, bool) or not isinstance(x, (int, float)) or (
                scalar == "int" and not isinstance(x, int)):
            ok = False
        else:
            if scalar == "float":
                x = float(x)
            noun = self._nouns()[0]
            ok = not (math.isnan(x) or (math.isinf(x) and not self.allow_inf))
            if ok and self.low is not None and (x < self.low or (self.low_open and x == self.low)):
                ok, expected = False, f"{noun} {'>' if self.low_open else '>='} {self.low:g}"
            elif ok and self.high is not None and x > self.high:
                ok, expected = False, f"{noun} <= {self.high:g}"
        if not ok:
            raise ParameterError(f"{where}: expected {expected}, got {x!r}")
        return x


Schema = tuple[Param, ...]
# Parameters that rclpy declares on every node itself and applies itself (use_sim_time: the
# node's clock follows /clock). A schema lists them like its own, so that they are described,
# checked, written to config/gains.yaml and documented; the node skeleton declares them no
# second time and leaves their effect to rclpy.
ROS_DECLARED = ("use_sim_time",)


def use_sim_time(meaning: str) -> Param:
    """rclpy's ``use_sim_time`` as a schema entry (default false, as rclpy's), changeable at
    run time as on any rclpy node; ``meaning`` says what the node's clock is used for."""
    return Param("use_sim_time", "bool", False,
                 "the node's clock is /clock's sim time (false: the system clock), as in any "
                 f"rclpy node; {meaning}", runtime=True)
# a wait_for_readers parameter: node names, none blank
READERS = {"nonblank": True, "noun": "a node name (like arm_recorder)",
           "plural": "node names (like arm_recorder)"}


def by_name(schema: Schema) -> dict[str, Param]:
    return {p.name: p for p in schema}


def defaults(schema: Schema) -> dict[str, Any]:
    """{name: default} of a schema, in its order (lists copied)."""
    return {p.name: list(p.default) if p.is_array else p.default for p in schema}


def check_all(schema: Schema, values: dict, n: int | None = None, where: str = "") -> dict:
    """Every given value checked (unknown names refused), normalised; ParameterError naming
    ``where`` (a file and section) and the parameter."""
    known = by_name(schema)
    out = {}
    for name, value in values.items():
        if name not in known:
            raise ParameterError(f"{where}{name}: not a parameter of this node (expected one "
                                 f"of {', '.join(known)})")
        try:
            out[name] = known[name].check(value, n)
        except ParameterError as error:
            raise ParameterError(f"{where}{error}") from None
    return out


def markdown_table(schema: Schema) -> str:
    """The README's table of a node's parameters, generated from its schema."""
    rows = ["| parameter | type | default | unit | range | run time | loop | meaning |",
            "|---|---|---|---|---|---|---|---|"]
    for p in schema:
        default = yaml_text(p.default)
        loop = ("yes" if p.loop else "no") + (f", follows `{p.follows}`" if p.follows else "")
        rows.append(f"| `{p.name}` | {p.kind} | `{default}` | {p.unit} | {p.range_text()} | "
                    f"{'yes' if p.runtime else 'no'} | {loop} | {p.description} |")
    return "\n".join(rows)


def yaml_text(value) -> str:
    """A default as the parameter files and the README write it."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return f'"{value}"' if value == "" else value
    if isinstance(value, list):
        return "[" + ", ".join(yaml_text(v) for v in value) + "]"
    return repr(value)
