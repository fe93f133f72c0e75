"""ROS parameter declarations: each parameter's default, type, unit and doc in one :class:`Param`,
and the ``config/*.yaml`` and docs tables generated from them (ROS-free, Python 3.8).

A node's parameters are a tuple of :class:`Param` (and :class:`Section` headings) in its params
module (:data:`gate_sim.ros.sim_params.PARAMS`, :data:`gate_policy.node_params.PARAMS`); a parameter
that is also a dataclass field is declared on the field with :func:`param` and taken into the
table with :func:`from_field`. ``scripts/gen_params.py`` writes the yaml files and the docs tables
from them; ``tests/test_params_generated.py`` fails when the checked-in files disagree.
"""
from __future__ import annotations

import dataclasses
import json
import re
import textwrap
from typing import Any

#: Width of the generated yaml files and the column their comments start at.
YAML_WIDTH = 100
COMMENT_COLUMN = 26
_META = "gate_sim.param"
_SAME = object()


@dataclasses.dataclass(frozen=True)
class Param:
    """One ROS parameter (private name without ``~``).

    ``default``: the value the node uses when the parameter is unset (written to the yaml);
    ``type``: its type name (derived from ``default`` when empty); ``unit``: SI unit or "";
    ``doc``: what it means (the yaml comment and the docs table's text); ``yaml``: ``"value"``
    (written), ``"example"`` (a commented-out ``name: example`` line: unset by default) or
    ``"comment"`` (not set in the yaml on purpose: only its doc, as a comment).
    """

    name: str
    default: Any
    doc: str
    unit: str = ""
    type: str = ""
    yaml: str = "value"
    example: Any = None

    def __post_init__(self):
        if self.yaml not in ("value", "example", "comment"):
            raise ValueError("Param %s: yaml must be value, example or comment" % self.name)
        if not self.type:
            object.__setattr__(self, "type", type_name(self.default))


@dataclasses.dataclass(frozen=True)
class Section:
    """A heading (and optional comment text) between the parameters of the generated yaml."""

    title: str
    text: str = ""


def type_name(value):
    """The yaml-level type name of a value: bool, int, float, str, list or dict."""
    for t, name in ((bool, "bool"), (int, "int"), (float, "float"), (str, "str"),
                    ((list, tuple), "list"), (dict, "dict")):
        if isinstance(value, t):
            return name
    raise ValueError("no type name for %r: give Param(type=...)" % (value,))


def param(default=dataclasses.MISSING, *, doc, unit="", default_factory=dataclasses.MISSING,
          ros_default=_SAME, type="", yaml="value", example=None):
    """A dataclass field that is also a ROS parameter: its default (``ros_default`` when the
    parameter's unset value differs from the field's), unit and doc, read by :func:`from_field`."""
    meta = {_META: {"doc": doc, "unit": unit, "ros_default": ros_default, "type": type,
                    "yaml": yaml, "example": example}}
    if default_factory is not dataclasses.MISSING:
        return dataclasses.field(default_factory=default_factory, metadata=meta)
    return dataclasses.field(default=default, metadata=meta)


def from_field(cls, name):
    """The :class:`Param` declared by :func:`param` on dataclass ``cls``'s field ``name``."""
    f = {f.name: f for f in dataclasses.fields(cls)}[name]
    if _META not in f.metadata:
        raise ValueError("%s.%s is not declared with gate_sim.ros.param_decl.param()"
                         % (cls.__name__, name))
    m = dict(f.metadata[_META])
    default = m.pop("ros_default")
    if default is _SAME:
        default = f.default if f.default_factory is dataclasses.MISSING else f.default_factory()
    return Param(name, default, **m)


def field_params(cls):
    """The names of ``cls``'s fields declared with :func:`param`, in order."""
    return tuple(f.name for f in dataclasses.fields(cls) if _META in f.metadata)


def only_params(table):
    """The :class:`Param` entries of a table (no sections)."""
    return tuple(p for p in table if isinstance(p, Param))


def defaults(table):
    """``{name: default}`` of a table's parameters."""
    return {p.name: p.default for p in only_params(table)}


def yaml_value(value):
    """``value`` in yaml flow style (lists on one line; strings quoted only where yaml needs it)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (int, float)):
        return repr(value)
    if isinstance(value, str):
        plain = re.match(r"^[A-Za-z_~/][A-Za-z0-9_.~/-]*$", value) and value.lower() not in (
            "true", "false", "yes", "no", "on", "off", "null", "none", "y", "n")
        return value if plain else json.dumps(value)
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(yaml_value(v) for v in value) + "]"
    if isinstance(value, dict):
        return "{" + ", ".join("%s: %s" % (k, yaml_value(v)) for k, v in value.items()) + "}"
    raise ValueError("no yaml for %r" % (value,))


def _comment(p):
    return (p.unit + ": " if p.unit else "") + p.doc


def _wrapped(lead, text, column=COMMENT_COLUMN, width=YAML_WIDTH):
    """``lead`` then ``text`` as a yaml comment from ``column`` on, continued lines aligned."""
    if len(lead) + 2 > column + 12:  # a long value: the comment above it
        return ["# " + line for line in textwrap.wrap(text, width - 2)] + [lead]
    col = max(column, len(lead) + 2)
    lines = textwrap.wrap(text, width - col - 2) or [""]
    out = [lead.ljust(col) + "# " + lines[0]]
    out += [" " * col + "# " + line for line in lines[1:]]
    return [line.rstrip() for line in out]


def render_yaml(table, header="", footer=""):
    """The ``config/*.yaml`` text of a table: ``header`` and ``footer`` as comments, each
    parameter as ``name: default  # unit: doc`` (see :class:`Param`'s ``yaml``)."""
    out = ["# " + line if line else "#" for line in header.splitlines()]
    for p in table:
        if isinstance(p, Section):
            out.append("")
            out.append(("# --- %s " % p.title).ljust(YAML_WIDTH, "-"))
            out += ["# " + line for line in textwrap.wrap(p.text, YAML_WIDTH - 2)]
        elif p.yaml == "value":
            out += _wrapped("%s: %s" % (p.name, yaml_value(p.default)), _comment(p))
        elif p.yaml == "example":
            out += _wrapped("# %s: %s" % (p.name, yaml_value(p.example)),
                            _comment(p))
        else:
            out += ["# " + line for line in textwrap.wrap(
                "%s (not set here): %s" % (p.name, _comment(p)), YAML_WIDTH - 2)]
    if footer:
        out.append("")
        out += ["# " + line if line else "#" for line in footer.splitlines()]
    return "\n".join(out) + "\n"


def render_markdown(table):
    """The docs table of a table's parameters: name, default, type, unit, meaning."""
    rows = ["| Parameter | Default | Type | Unit | Meaning |",
            "|-----------|---------|------|------|---------|"]
    for p in only_params(table):
        default = "unset" if p.yaml != "value" else "`%s`" % yaml_value(p.default)
        rows.append("| `%s` | %s | %s | %s | %s |" % (p.name, default, p.type, p.unit or "",
                                                     p.doc.replace("|", "\\|")))
    return "\n".join(rows) + "\n"


def begin_marker(key):
    return "<!-- BEGIN generated %s: scripts/gen_params.py; do not edit -->" % key


def end_marker(key):
    return "<!-- END generated %s -->" % key


def replace_block(text, key, block):
    """``text`` with the lines between :func:`begin_marker` and :func:`end_marker` of ``key``
    replaced by ``block``.

    :raises ValueError: the markers are missing.
    """
    begin, end = begin_marker(key), end_marker(key)
    i, j = text.find(begin), text.find(end)
    if i < 0 or j < i:
        raise ValueError("no %r ... %r block" % (begin, end))
    return text[:i + len(begin)] + "\n" + block + text[j:]


def main(table, header="", footer="", argv=None):
    """``python -m <params module> --yaml | --markdown``: print the generated yaml or docs table
    of ``table``."""
    import argparse

    ap = argparse.ArgumentParser(description="Print the generated config yaml or docs table of "
                                 "the node's parameter declarations.")
    what = ap.add_mutually_exclusive_group(required=True)
    what.add_argument("--yaml", action="store_true")
    what.add_argument("--markdown", action="store_true")
    print(render_yaml(table, header, footer) if ap.parse_args(argv).yaml
          else render_markdown(table), end="")
