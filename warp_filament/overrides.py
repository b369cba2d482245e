"""``--set key=value`` overrides of a scene, sweep or map file, applied to the parsed TOML before it
is validated, so that an override is checked exactly like the file (an unknown key or table, a
value out of range: the same SceneError naming the field).

A key is a dotted path into the file's tables (``drive.bu``, ``sweep.runs_per_point``,
``sweep.axes.bu``); a value is a TOML value (``300``, ``1e-10``, ``true``, ``[5.0, 50.0]``,
``{log = [1, 1e3, 9]}``, ``"bdf2"``); a bare word that is not one (``bdf2``) is taken as a string.
Missing tables on the path are created; later items win over earlier ones.
"""
from __future__ import annotations

import copy
import re
import tomllib

from .validate import SceneError

BARE_WORD = re.compile(r"[A-Za-z_][A-Za-z0-9_.+-]*")


def parse_item(item: str) -> tuple[list[str], object]:
    """(key path, value) of one ``key=value`` item; a SceneError naming the item otherwise."""
    key, eq, text = item.partition("=")
    path = key.strip().split(".")
    if not eq or len(path) < 2 or not all(BARE_WORD.fullmatch(p) for p in path):
        raise SceneError(f"--set {item}: give table.key=value (e.g. drive.bu=300, sweep.runs_per_point=16)")
    text = text.strip()
    try:
        value = tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        if not BARE_WORD.fullmatch(text):
            raise SceneError(f"--set {item}: {text!r} is not a TOML value") from None
        value = text
    return path, value


def apply(d: dict, items) -> dict:
    """A copy of the parsed file ``d`` with every ``key=value`` of ``items`` set."""
    out = copy.deepcopy(d)
    for item in items:
        path, value = parse_item(item)
        table = out
        for i, name in enumerate(path[:-1]):
            table = table.setdefault(name, {})
            if not isinstance(table, dict):
                raise SceneError(f"--set {item}: {'.'.join(path[:i + 1])} is a value, not a table")
        table[path[-1]] = value
    return out
