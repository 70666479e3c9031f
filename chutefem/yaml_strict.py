"""YAML for case and sweep files, read strictly.

PyYAML's safe loader with three changes, each refusing or fixing something
that would otherwise pass silently:

- a key given twice in one mapping is an error naming its key path and both
  lines (PyYAML keeps the second one without a word);
- a non-finite number (``.inf``, ``.nan``, or ``1e400``, which overflows)
  anywhere in the document is an error naming its key path and line: no input
  of the model is infinite, and ``chute.length: .inf`` would march forever;
- numbers in exponent form without a dot (``1e-6``, ``2E5``) are numbers, as in
  YAML 1.2; PyYAML follows YAML 1.1 and reads them as strings, which the
  case schema's strict types would then refuse;
- an integer of more than MAX_INT_DIGITS digits is refused like a non-finite
  number (it is beyond every double; Python would refuse to convert one of more
  than 4300 digits with an error that names no key).

Messages repeat a value or key cut to 80 characters (errors.clip).

The checks run on the composed node tree, before anything is constructed, so
that every message can name the line.
"""

from __future__ import annotations

import math
import re
from typing import Any

import yaml

from .errors import InputError, clip

_FLOAT_TAG = "tag:yaml.org,2002:float"
_INT_TAG = "tag:yaml.org,2002:int"
MAX_INT_DIGITS = 309  # 10**309 > the largest double


class _Loader(yaml.SafeLoader):
    """SafeLoader that also reads YAML 1.2 exponent floats (1e-6)."""


_Loader.add_implicit_resolver(
    _FLOAT_TAG,
    re.compile(r"^[-+]?(?:[0-9][0-9_]*(?:\.[0-9_]*)?|\.[0-9_]+)[eE][-+]?[0-9]+$"),
    list("-+0123456789."),
)


def key_path(parts: tuple) -> str:
    """``('grid', 'chute.length', 1)`` -> ``grid.chute.length[1]``."""
    out = ""
    for p in parts:
        out += f"[{p}]" if isinstance(p, int) else (f".{p}" if out else str(p))
    return clip(out) if out else "(top level)"


def _line(mark, lines: bool) -> str:
    return f" (line {mark.line + 1})" if lines else ""


def _check(node: yaml.Node, path: tuple, loader: _Loader, source: str, seen: set[int], lines: bool) -> None:
    if id(node) in seen:  # an alias: its anchor was checked where it was defined
        return
    seen.add(id(node))
    if isinstance(node, yaml.MappingNode):
        first_line: dict[tuple[str, str], int] = {}
        for key_node, value_node in node.value:
            key = key_node.value if isinstance(key_node, yaml.ScalarNode) else "?"
            ident = (key_node.tag, key)
            if key != "<<" and ident in first_line:  # '<<' is YAML's merge key, an override on purpose
                where = f" (lines {first_line[ident]} and {key_node.start_mark.line + 1})" if lines else ""
                raise InputError(
                    f"{source}: key '{key_path(path + (key,))}' is given twice{where}; YAML would keep the second "
                    "silently. Keep one of them and retry."
                )
            first_line[ident] = key_node.start_mark.line + 1
            _check(value_node, path + (key,), loader, source, seen, lines)
    elif isinstance(node, yaml.SequenceNode):
        for i, item in enumerate(node.value):
            _check(item, path + (i,), loader, source, seen, lines)
    elif isinstance(node, yaml.ScalarNode) and _is_infinite(node, loader):
        raise InputError(
            f"{source}: {key_path(path)} = {clip(node.value)}{_line(node.start_mark, lines)} is not a finite "
            "number; every number in a case or sweep file must be finite (.inf and .nan are refused, and so "
            "is a number too large for a double). Give a finite value and retry."
        )


def _is_infinite(node: yaml.ScalarNode, loader: _Loader) -> bool:
    """A float that is not finite, or an integer too long for any double (counted, not converted)."""
    if node.tag == _FLOAT_TAG:
        return not math.isfinite(loader.construct_yaml_float(node))
    if node.tag == _INT_TAG:
        return sum(c.isdigit() for c in node.value) > MAX_INT_DIGITS
    return False


def parse(text: str, source: str, prefix: tuple = (), lines: bool = True) -> Any:
    """Parse one YAML document with the checks above (InputError naming ``source``).

    Syntax errors propagate as ``yaml.YAMLError`` for the caller to word; an
    empty document is ``None``. ``prefix`` is the key path the document sits
    under (a ``--set`` value), so that messages name the full path; ``lines``
    says whether line numbers mean anything to the user (not for a one-line value).
    """
    loader = _Loader(text)
    try:
        node = loader.get_single_node()
        if node is None:
            return None
        _check(node, tuple(prefix), loader, source, set(), lines)
        return loader.construct_document(node)
    finally:
        loader.dispose()


def syntax_message(exc: yaml.YAMLError) -> str:
    """'at line L, column C: problem' for a PyYAML syntax error."""
    mark = getattr(exc, "problem_mark", None)
    where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark else ""
    problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
    return f"{where}: {problem}"
