"""Setting values in a parameter file's text, keeping everything else as it was: the comments
(the CHOICE notes), the order, the layout. What calibration (`rlg calibrate --write`) and
fitting write back into a user's file; a YAML round trip would drop the comments.

The file is a ROS 2 parameter file (rlg_sim.params.config): `<section>: ros__parameters: {...}` with
nested block mappings. A key is dotted inside its section's ros__parameters, as
`rlg_sim.params.config` names them (`touchdown.effort_threshold_nm` in `/**`, `zero_offsets_rad` in
`servo_bridge`). Each value is written on its key's line in flow style (a list as
`[a, b, c]`), and the line's trailing comment stays. After the edit the text is parsed again
and compared with what was asked: an edit that would change anything else raises.
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping, Sequence
from typing import Any

import yaml

_KEY = re.compile(r"^(?P<indent> *)(?P<key>[^\s#:][^:#]*?|\"[^\"]*\"|'[^']*'):(?P<rest>.*)$")


class ConfigEditError(ValueError):
    """A key the text does not have where it should, or an edit that did not come out right."""


def format_value(value: Any) -> str:
    """A value as a parameter file writes it, in flow style: floats in their shortest exact
    form (repr), booleans as true/false, lists as [a, b], strings quoted where YAML needs it."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if not math.isfinite(value):
            raise ConfigEditError(f"value {value!r}: a parameter file takes finite numbers")
        return repr(value)
    if isinstance(value, str):
        text = yaml.safe_dump(value, default_flow_style=True, width=10_000).strip()
        return text.removesuffix("\n...").removesuffix("...").strip()
    if isinstance(value, Sequence):
        return "[" + ", ".join(format_value(v) for v in value) + "]"
    raise ConfigEditError(f"value {value!r}: expected a number, bool, string or list")


def _unquote(key: str) -> str:
    return key[1:-1] if key[:1] in "\"'" and key[-1:] == key[:1] else key


def _split_comment(rest: str) -> tuple[str, str]:
    """A line's value part and its trailing comment (with the spaces before it)."""
    quote = None
    for i, ch in enumerate(rest):
        if quote:
            if ch == quote:
                quote = None
        elif ch in "\"'":
            quote = ch
        elif ch == "#" and (i == 0 or rest[i - 1] in " \t"):
            j = i
            while j > 0 and rest[j - 1] in " \t":
                j -= 1
            return rest[:j], rest[j:]
    return rest.rstrip(), ""


def _value_end(lines: list[str], start: int, value: str) -> int:
    """The last line of a value that begins on line `start` (a flow list may go on)."""
    depth = value.count("[") - value.count("]") + value.count("{") - value.count("}")
    end = start
    while depth > 0 and end + 1 < len(lines):
        end += 1
        body, _ = _split_comment(lines[end])
        depth += body.count("[") - body.count("]") + body.count("{") - body.count("}")
    return end


def _find(lines: list[str], path: Sequence[str], section: str) -> tuple[int, int]:
    """The line of `path` (section, ros__parameters, keys...) and its indent, or raises."""
    lo, hi, indent = 0, len(lines), -1
    found = -1
    for depth, name in enumerate(path):
        found, child_indent = -1, None
        for i in range(lo, hi):
            m = _KEY.match(lines[i])
            if lines[i].strip() == "" or lines[i].lstrip().startswith("#") or m is None:
                continue
            n = len(m["indent"])
            if n <= indent:
                hi = i
                break
            if child_indent is None:
                child_indent = n
            if n == child_indent and _unquote(m["key"].strip()) == name:
                found = i
                break
        if found < 0:
            where = ".".join(path[2:depth]) or "ros__parameters"
            raise ConfigEditError(
                f"section {section!r} has no key {name!r}"
                + ("" if depth < 2 else f" under {where}"))
        indent, lo = child_indent, found + 1
        # The block of this key ends at the next line indented as far or less.
        hi = len(lines)
        for i in range(lo, len(lines)):
            m = _KEY.match(lines[i])
            if m is not None and lines[i].strip() and len(m["indent"]) <= indent:
                hi = i
                break
    return found, indent


def set_values(text: str, section: str, values: Mapping[str, Any], note: str = "") -> str:
    """The parameter-file text with each dotted key of `section` set to its value; `note`
    (one line, e.g. who measured it and when) goes in a comment line above each changed key.

    Raises ConfigEditError naming a key the section does not have (or a key whose value is a
    mapping, not a value), and if the edited text would parse to anything but the original
    with these values set.
    """
    if "\n" in note:
        raise ConfigEditError("note: expected one line")
    lines = text.splitlines(keepends=True)
    for key, value in values.items():
        path = [section, "ros__parameters", *key.split(".")]
        line, _ = _find([ln.rstrip("\n") for ln in lines], path, section)
        m = _KEY.match(lines[line].rstrip("\n"))
        assert m is not None
        body, comment = _split_comment(m["rest"])
        if body.strip() == "":
            raise ConfigEditError(f"{section}: {key} is a group of keys, not a value")
        end = _value_end([ln.rstrip("\n") for ln in lines], line, body)
        if end > line:  # a value over several lines: the comment of its last line stays
            _, comment = _split_comment(lines[end].rstrip("\n"))
        new = f"{m['indent']}{m['key']}: {format_value(value)}"
        pad = max(len(body) + len(m["indent"]) + len(m["key"]) + 1, len(new))
        if comment:
            # keep the comment's column where the new value fits before it
            gap = len(comment) - len(comment.lstrip(" \t"))
            new = new.ljust(pad) + " " * max(gap, 1) + comment.lstrip(" \t")
        above = [f"{m['indent']}# {note}\n"] if note else []
        lines[line:end + 1] = [*above, new + "\n"]
    out = "".join(lines)
    _check(text, out, section, values)
    return out


def _check(before: str, after: str, section: str, values: Mapping[str, Any]) -> None:
    want = yaml.safe_load(before)
    for key, value in values.items():
        node = want[section]["ros__parameters"]
        *parents, leaf = key.split(".")
        for p in parents:
            node = node[p]
        node[leaf] = list(value) if isinstance(value, Sequence) and not isinstance(
            value, str) else value
    got = yaml.safe_load(after)
    if got != want:
        raise ConfigEditError(f"editing {section}: {', '.join(values)} would change more than "
                              "those keys (an unusual layout on their lines?)")
