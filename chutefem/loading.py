"""Loading a case: YAML files and command-line overrides into a validated :class:`~chutefem.schema.Case`.

The YAML is read by ``yaml_strict`` (duplicate keys and non-finite numbers refused with
their line); validation errors become one paragraph naming each key path, the value
given (cut to 80 characters), what is allowed and the field's description
(``format_validation_error``). Before any parsing, a file over MAX_FILE_BYTES is refused
(a case is a few hundred bytes; a file that large is the wrong file) and bytes that are
not UTF-8 are named by line and column. A sweep file given where a case is expected (and
the reverse, runs/sweep.py) is named as such, with the command it is for.
"""

from __future__ import annotations

import difflib
from pathlib import Path
from typing import Any

import yaml
from pydantic import BaseModel, ValidationError

from . import yaml_strict
from .errors import InputError, clip
from .schema import Case

MAX_FILE_BYTES = 1_000_000  # case and sweep files: the largest in cases/ is ~2 kB
SWEEP_KEYS = ("base", "grid")  # what makes a YAML file a sweep (runs/sweep.py)


def _field_description(model: type[BaseModel], loc: tuple) -> str | None:
    """Walk the schema along an error location to the field's description."""
    cur: Any = model
    desc = None
    for key in loc:
        if not (isinstance(cur, type) and issubclass(cur, BaseModel)) or key not in cur.model_fields:
            return desc
        field = cur.model_fields[key]
        desc = field.description
        ann = field.annotation
        nxt = None
        for cand in getattr(ann, "__args__", (ann,)):
            if isinstance(cand, type) and issubclass(cand, BaseModel):
                nxt = cand
        cur = nxt
    return desc


def _known_keys(model: type[BaseModel], loc: tuple) -> list[str]:
    cur: Any = model
    for key in loc:
        if not (isinstance(cur, type) and issubclass(cur, BaseModel)) or key not in cur.model_fields:
            return []
        ann = cur.model_fields[key].annotation
        blocks = (c for c in getattr(ann, "__args__", (ann,)) if isinstance(c, type) and issubclass(c, BaseModel))
        cur = next(blocks, None)
    return list(cur.model_fields) if cur is not None else []


def _kind(value: Any) -> str | None:
    """What kind of value was given, in the user's terms (YAML reads yes/no/on/off as booleans)."""
    if isinstance(value, dict):
        return "a block"
    if isinstance(value, list):
        return "a list"
    return {bool: "a boolean", int: "an integer", float: "a decimal number", str: "a string"}.get(type(value))


def _given(value: Any) -> str:
    kind = _kind(value)
    return f" ({kind})" if kind else ""


def _type_hint(kind: str, value: Any) -> str:
    """Say how to write what was meant, for the errors strict types raise."""
    if kind in ("float_type", "int_type") and isinstance(value, str):
        return "; write the number without quotes"
    if kind == "int_type" and isinstance(value, float):
        return "; write a whole number without a decimal point"
    if kind in ("float_type", "int_type") and isinstance(value, bool):
        return "; YAML reads yes/no/on/off/true/false as booleans: give a number"
    if kind == "string_type" and isinstance(value, bool):
        return "; YAML reads yes/no/on/off/true/false as booleans: quote the text"
    if kind == "string_type" and isinstance(value, (int, float)):
        return "; quote it to use it as text"
    if kind == "bool_type":
        return "; write true or false"
    if kind == "finite_number":
        return " (.inf and .nan are refused)"
    if kind in ("model_type", "model_attributes_type", "dict_type") and value is None:
        return "; the block is empty: give its keys or remove it"
    return ""


def format_validation_error(err: ValidationError, source: str) -> str:
    lines = []
    for e in err.errors():
        loc = tuple(str(p) for p in e["loc"] if not str(p).startswith("function-"))
        path = ".".join(loc) or "(top level)"
        if e["type"] == "extra_forbidden":
            known = _known_keys(Case, loc[:-1])
            hint = difflib.get_close_matches(loc[-1], known, n=1)
            msg = f"unknown key '{clip(path)}'"
            msg += f" (did you mean '{hint[0]}'?)" if hint else ""
            msg += f"; allowed here: {', '.join(known)}" if known else ""
        else:
            text = e["msg"].removeprefix("Value error, ")
            shown = e.get("input")
            value = "" if shown is None or isinstance(shown, dict) else f" = {clip(repr(shown))}{_given(shown)}"
            desc = _field_description(Case, loc)
            msg = f"{path}{value}: {text}{_type_hint(e['type'], shown)}" + (f" [{desc}]" if desc else "")
        lines.append(msg)
    return f"invalid case {source}: " + "; ".join(lines) + ". Fix the case file (or the --set override) and retry."


def apply_overrides(data: dict, overrides: list[str]) -> dict:
    """Apply ``key.path=value`` strings (value parsed as YAML, strictly) to a nested dict."""
    data = _deepcopy(data)
    for item in overrides:
        label = f"--set {clip(repr(item))}"
        if "=" not in item:
            raise InputError(f"{label}: expected key.path=value, e.g. --set chute.theta_deg=29")
        key, raw = item.split("=", 1)
        parts = [p for p in key.strip().split(".") if p]
        if not parts:
            raise InputError(f"{label}: empty key path")
        try:
            value = yaml_strict.parse(raw, label, tuple(parts), lines=False) if raw.strip() else None
        except yaml.YAMLError:  # not YAML (e.g. an unbalanced bracket): the text itself, for the schema to judge
            value = raw
        node = data
        for i, p in enumerate(parts[:-1]):
            nxt = node.get(p)
            if nxt is None:
                nxt = node[p] = {}
            if not isinstance(nxt, dict):
                raise InputError(f"{label}: '{'.'.join(parts[: i + 1])}' is a value, not a block")
            node = nxt
        node[parts[-1]] = value
    return data


def _deepcopy(d):
    return {k: _deepcopy(v) for k, v in d.items()} if isinstance(d, dict) else d


def _block_type(model: type[BaseModel], key: str) -> type[BaseModel] | None:
    """The block (pydantic model) a field of ``model`` holds, or None for a plain value."""
    field = model.model_fields.get(key)
    if field is None:
        return None
    ann = field.annotation
    return next((c for c in getattr(ann, "__args__", (ann,)) if isinstance(c, type) and issubclass(c, BaseModel)),
                None)


def check_blocks(data: dict, source: str, model: type[BaseModel] = Case, path: tuple = ()) -> None:
    """An InputError naming the key of the first block written as something else than a mapping
    (``material:`` as a YAML list, a number, a string): the schema's own message would name no key."""
    for key, value in data.items():
        block = _block_type(model, key) if isinstance(key, str) else None
        if block is None or value is None:
            continue
        where = yaml_strict.key_path(path + (key,))
        if not isinstance(value, dict):
            keys = ", ".join(block.model_fields)
            raise InputError(
                f"invalid case {source}: '{where}' must be a block of keys (a YAML mapping: one 'key: value' "
                f"per line, indented under '{key}:'), not {_kind(value) or type(value).__name__}; its keys "
                f"are {keys}. Fix the case file (or the --set override) and retry."
            )
        check_blocks(value, source, block, path + (key,))


def case_from_dict(data: Any, source: str = "<dict>", base_dir: Path | None = None) -> Case:
    if not isinstance(data, dict):
        raise InputError(
            f"invalid case {source}: the file must be a YAML mapping of blocks (name, scene, chute, ...), "
            f"not {type(data).__name__}"
        )
    check_blocks(data, source)
    try:
        return Case.model_validate(data, context={"base_dir": base_dir})
    except ValidationError as err:
        raise InputError(format_validation_error(err, source)) from None


def _read_text(path: Path, what: str) -> str:
    """The text of a case or sweep file: at most MAX_FILE_BYTES, UTF-8 (the bad byte named by line)."""
    if path.is_dir():
        raise InputError(f"{what} path {path} is a folder; give a YAML {what}")
    try:
        size = path.stat().st_size
        if size > MAX_FILE_BYTES:
            raise InputError(
                f"{what} {path} is {size / 1e6:.1f} MB; case and sweep files are at most {MAX_FILE_BYTES // 10**6} MB "
                "(a case is a few hundred bytes of YAML). Check that this is the file you meant."
            )
        data = path.read_bytes()
    except FileNotFoundError:
        raise InputError(f"{what} {path} does not exist") from None
    except OSError as exc:
        raise InputError(f"{what} {path} cannot be read: {exc.strerror or exc}") from None
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = data.count(b"\n", 0, exc.start) + 1
        column = exc.start - (data.rfind(b"\n", 0, exc.start) + 1) + 1
        raise InputError(
            f"{what} {path} is not UTF-8 text: byte 0x{data[exc.start]:02x} at line {line}, column {column} "
            "cannot be decoded. Save the file as UTF-8 (or remove the character) and retry."
        ) from None


def read_case_dict(path: Path, what: str = "case file") -> dict:
    """The YAML document of a case (or sweep) file, read strictly (yaml_strict); never empty."""
    path = Path(path)
    text = _read_text(path, what)
    try:
        data = yaml_strict.parse(text, f"{what} {path}")
    except yaml.YAMLError as exc:
        where = yaml_strict.syntax_message(exc)
        raise InputError(f"{what} {path} is not valid YAML{where}. Fix the syntax and retry.") from None
    if data is None:
        raise InputError(
            f"{what} {path} is empty (or holds only comments). An empty file is not taken as the default "
            "case: give at least a name (e.g. 'name: my_case'; every other key has a default), or omit the "
            "case argument to run the built-in default case."
        )
    return data


def is_sweep(data: Any) -> bool:
    """A sweep file's document (runs/sweep.py: a base case and a grid), not a case."""
    return isinstance(data, dict) and all(k in data for k in SWEEP_KEYS)


def load_case(path: Path | None = None, overrides: list[str] | None = None) -> Case:
    """Load and validate a case file (None: the built-in default case)."""
    if path is None:
        data, source, base = {}, "<built-in default>", None
    else:
        data, source, base = read_case_dict(Path(path)), str(path), Path(path).resolve().parent
    if is_sweep(data):
        raise InputError(
            f"{path} is a sweep file (it has base: and grid:), not a case: run it with 'chutefem sweep {path}' "
            f"(and check every point with 'chutefem validate {path}'); the other commands take a case file."
        )
    if overrides:
        if not isinstance(data, dict):
            raise InputError(f"invalid case {source}: the file must be a YAML mapping")
        data = _paths_from_here(apply_overrides(data, overrides), overrides)
    return case_from_dict(data, source, base)


def override_keys(overrides: list[str]) -> list[str]:
    """The key paths of ``--set key.path=value`` strings (already checked by apply_overrides), in
    order, each once (the last value of a key given twice is the one that counts)."""
    keys = [".".join(p for p in item.split("=", 1)[0].strip().split(".") if p) for item in overrides]
    return list(dict.fromkeys(reversed(keys)))[::-1]


def _paths_from_here(data: dict, overrides: list[str]) -> dict:
    """A file path given with --set (a table's ``file``, ``numerics.mesh``) is relative to the current
    folder, as on any command line; a path written in the case file stays relative to the case file."""
    for item in overrides:
        key = item.split("=", 1)[0].strip()
        if not (key.endswith(".file") or key == "numerics.mesh"):
            continue
        node = data
        *parents, last = [p for p in key.split(".") if p]
        for p in parents:
            node = node.get(p) if isinstance(node, dict) else None
        if isinstance(node, dict) and isinstance(node.get(last), str) and not Path(node[last]).is_absolute():
            node[last] = str(Path.cwd() / node[last])
    return data
