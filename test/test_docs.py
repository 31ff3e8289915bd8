"""The documentation agrees with the code: every `rlg` command the README and doc/ show
parses with the real parser (its subcommand's --help too), the topic table
(rlg_nodes.ros.topics.TOPICS, from which the docs' topic page is built) names exactly the
topics the nodes' sources publish and subscribe to, and the README stays short.

Commands are taken from the fenced shell blocks (sh, bash, shell, console) of README.md and
doc/**/*.md (the generated API pages left out), one per line (backslash continuations
joined), cut at the first shell operator (&&, |, ;, >). Placeholders in capitals (DIR, FILE,
BAG) stand for any path and are passed as they are; `[--flag]` is the flag; `...` is
dropped.
"""

from __future__ import annotations

import argparse
import ast
import contextlib
import io
import re
import shlex
from pathlib import Path

import pytest

from rlg_nodes import cli
from rlg_nodes.ros.node_params import DEFAULT_BAG_TOPICS
from rlg_nodes.ros.topics import TOPICS

REPO = Path(__file__).resolve().parent.parent
README_MAX_LINES = 250
SHELL_FENCES = {"sh", "bash", "shell", "console"}
OPERATORS = {"&&", "||", "|", ";", ">", ">>", ">&", "<", "&"}
NODE_FILES = ("imu_node", "servo_bridge", "touchdown_detector", "level_controller",
              "sim_plant", "gear_visualizer", "bag_recorder")
PUBLISH = {"create_publisher", "create_lifecycle_publisher"}
SUBSCRIBE = {"create_subscription"}


# -- the commands the docs show -------------------------------------------------------------

def doc_files() -> list[Path]:
    docs = sorted(p for p in (REPO / "doc").rglob("*.md")
                  if "api" not in p.relative_to(REPO / "doc").parts[:2]
                  and "_build" not in p.parts)
    return [REPO / "README.md", *docs]


def shell_lines(text: str) -> list[str]:
    """The lines of the fenced shell blocks of a Markdown text, continuations joined."""
    out: list[str] = []
    fence: str | None = None
    shell = False
    pending = ""
    for line in text.splitlines():
        stripped = line.strip()
        marker = re.match(r"(`{3,}|~{3,})(.*)", stripped)
        if fence is None and marker:
            fence = marker.group(1)
            shell = marker.group(2).strip().split(" ")[0].strip("{}") in SHELL_FENCES
            continue
        if fence is not None and stripped.startswith(fence) and not stripped.strip(fence[0]):
            fence = None
            continue
        if fence is None or not shell:
            continue
        if stripped.endswith("\\"):
            pending += stripped[:-1].rstrip() + " "
            continue
        out.append(pending + stripped)
        pending = ""
    return out


def rlg_commands(line: str) -> list[list[str]]:
    """The arguments of each `rlg` (or .venv/bin/rlg) command on one shell line."""
    line = line.removeprefix("$ ")
    lexer = shlex.shlex(line, posix=True, punctuation_chars=True)
    lexer.whitespace_split, lexer.commenters = True, "#"
    try:
        tokens = list(lexer)
    except ValueError as exc:
        raise AssertionError(f"cannot split the shell line {line!r}: {exc}") from None
    commands: list[list[str]] = []
    current: list[str] | None = None
    at_start = True  # the next token that is no VAR=value assignment is a program
    for token in tokens:
        if token in OPERATORS:
            if current is not None:
                commands.append(current)
            current, at_start = None, True
            continue
        if current is None:
            if at_start and not re.fullmatch(r"[A-Za-z_][A-Za-z0-9_]*=.*", token):
                at_start = False
                if Path(token).name == "rlg":
                    current = []
            continue  # an assignment, or another program (ros2 run rlg ...) and its arguments
        if token in ("...", "[...]"):
            continue
        current.append(token[1:-1] if re.fullmatch(r"\[-[^\]]+\]", token) else token)
    if current is not None:
        commands.append(current)
    return commands


def shown_commands() -> dict[tuple[str, ...], str]:
    """{arguments: where it is shown} for every rlg command of the docs' shell blocks."""
    out: dict[tuple[str, ...], str] = {}
    for path in doc_files():
        for line in shell_lines(path.read_text()):
            for args in rlg_commands(line):
                out.setdefault(tuple(args), f"{path.relative_to(REPO)}: {line}")
    return out


def subcommand_path(parser: argparse.ArgumentParser, args: list[str]) -> list[str]:
    """The subcommand names at the start of `args` (["bag", "repair"] for rlg bag repair)."""
    path: list[str] = []
    rest = list(args)
    while rest:
        subs = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
        if not subs or rest[0] not in subs[0].choices:
            break
        parser = subs[0].choices[rest[0]]
        path.append(rest.pop(0))
    return path


def parse_problem(args: list[str]) -> str | None:
    """Why `rlg ARGS` does not parse (argparse's message), or None."""
    err = io.StringIO()
    try:
        with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
            cli.build_parser().parse_args(args)
    except SystemExit as exc:
        return f"exit {exc.code}: {err.getvalue().strip().splitlines()[-1:]}"
    return None


def help_problem(path: list[str]) -> str | None:
    """Why `rlg PATH --help` does not print its help and exit 0, or None."""
    out = io.StringIO()
    try:
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(io.StringIO()):
            cli.build_parser().parse_args([*path, "--help"])
    except SystemExit as exc:
        if exc.code == 0 and "usage: rlg" in out.getvalue():
            return None
        return f"exit {exc.code}"
    return "--help did not exit"


COMMANDS = shown_commands()


def test_the_collector_finds_the_commands_the_docs_show():
    paths = {tuple(subcommand_path(cli.build_parser(), list(a))) for a in COMMANDS}
    for expected in [("sim",), ("launch",), ("plot",), ("compare",), ("doctor",),
                     ("calibrate",), ("fit",), ("sweep",), ("campaign",), ("animate",),
                     ("bag", "repair"), ("bag", "info"), ("urdf",)]:
        assert expected in paths, f"no `rlg {' '.join(expected)}` found in the docs' blocks"
    # comments, operators, placeholders and continuations as the docstring says
    assert rlg_commands(".venv/bin/rlg sim --json   # exactly one JSON object") == \
        [["sim", "--json"]]
    assert rlg_commands("bash .ci/setup && .venv/bin/rlg urdf > x.urdf") == [["urdf"]]
    assert rlg_commands("rlg compare A B [--json]") == [["compare", "A", "B", "--json"]]
    assert rlg_commands("ros2 launch rlg sim.launch.py; X=1 rlg doctor") == [["doctor"]]
    assert shell_lines("```sh\nrlg sim \\\n  --json\n```\n```text\nrlg doctor: x\n```\n") == \
        ["rlg sim --json"]


def test_the_checks_fail_on_a_command_that_does_not_exist():
    assert parse_problem(["sim", "--no-such-flag"]) is not None
    assert parse_problem(["no-such-command"]) is not None
    assert parse_problem(["calibrate", "elbows"]) is not None
    assert help_problem(["no-such-command"]) is not None
    assert parse_problem(["sim", "--json"]) is None
    assert help_problem(["bag", "repair"]) is None


@pytest.mark.parametrize("path", sorted({tuple(subcommand_path(cli.build_parser(), list(a)))
                                         for a in COMMANDS}), ids=" ".join)
def test_every_subcommand_the_docs_show_has_help(path):
    assert path, "a command line without a subcommand: " + \
        "; ".join(w for a, w in COMMANDS.items() if not subcommand_path(cli.build_parser(),
                                                                           list(a)))
    assert help_problem(list(path)) is None, f"rlg {' '.join(path)} --help"


@pytest.mark.parametrize("args", sorted(COMMANDS), ids=" ".join)
def test_every_command_the_docs_show_parses(args):
    why = parse_problem(list(args))
    assert why is None, f"{COMMANDS[args]}\n  rlg {' '.join(args)}: {why}"


def test_readme_is_short():
    lines = (REPO / "README.md").read_text().splitlines()
    assert len(lines) <= README_MAX_LINES, \
        f"README.md has {len(lines)} lines (at most {README_MAX_LINES}): move detail to doc/"


# -- the topic table ------------------------------------------------------------------------

def node_sources() -> dict[str, ast.Module]:
    return {name: ast.parse((REPO / "rlg_nodes" / f"{name}.py").read_text())
            for name in NODE_FILES}


#: What an f-string's field in a topic name stands for: the nodes' only f-string topics are
#: per leg (sim/contact/{leg}, touchdown/{leg}); another kind of field fails the test below.
FIELD_VALUES = ("left", "right")


def _names(node: ast.AST) -> list[str]:
    """A string literal as itself, an f-string as its names for each leg, else []."""
    if isinstance(node, ast.Constant) and isinstance(node.value, str):
        return [node.value]
    if isinstance(node, ast.JoinedStr):
        return ["".join(v.value if isinstance(v, ast.Constant) else leg for v in node.values)
                for leg in FIELD_VALUES]
    return []


def endpoints(tree: ast.Module) -> list[tuple[str, str, str]]:
    """(publish|subscribe, topic name, message class name) of each create_publisher /
    create_lifecycle_publisher / create_subscription call whose topic is a literal."""
    out = []
    for call in ast.walk(tree):
        if not (isinstance(call, ast.Call) and isinstance(call.func, ast.Attribute)):
            continue
        kind = ("publish" if call.func.attr in PUBLISH else
                "subscribe" if call.func.attr in SUBSCRIBE else None)
        if kind is None:
            continue
        topic = call.args[1] if len(call.args) > 1 else next(
            (k.value for k in call.keywords if k.arg == "topic"), None)
        # a topic from a variable (bag_recorder's list, the visualizer's inputs) gives []
        msg = call.args[0]
        for name in _names(topic) if topic is not None else []:
            out.append((kind, name, msg.id if isinstance(msg, ast.Name) else ""))
    return out


def string_names(tree: ast.Module) -> set[str]:
    return {name for n in ast.walk(tree) for name in _names(n)}


def test_every_literal_topic_of_a_node_is_in_the_table_with_that_node():
    by_name = {t.name: t for t in TOPICS}
    found = 0
    for node, tree in node_sources().items():
        for kind, name, msg in endpoints(tree):
            assert name in by_name, f"{node} {kind}s {name!r}: not in rlg_nodes.ros.topics.TOPICS"
            t = by_name[name]
            side = t.publishers if kind == "publish" else t.subscribers
            assert node in side, f"TOPICS[{name!r}]: {node} {kind}s it, not listed"
            if msg:
                assert t.type.rsplit("/", 1)[-1] == msg, \
                    f"TOPICS[{name!r}] says {t.type}, {node} uses {msg}"
            found += 1
    assert found > 30  # the collector sees the nodes' calls


def test_every_table_entry_is_in_the_sources_of_the_nodes_it_names():
    trees = node_sources()
    literal = {node: endpoints(tree) for node, tree in trees.items()}
    for t in TOPICS:
        assert re.fullmatch(r"[a-z0-9_]+/msg/[A-Z][A-Za-z0-9]*", t.type), t.type
        assert t.publishers, f"{t.name}: nobody publishes it"
        for node in t.publishers:
            assert ("publish", t.name) in {(k, n) for k, n, _ in literal[node]}, \
                f"{t.name}: {node} does not publish it"
        for node in t.subscribers:
            if node == "bag_recorder":
                assert t.name in DEFAULT_BAG_TOPICS, \
                    f"{t.name}: bag_recorder listed, but not among its default topics"
            elif node == "gear_visualizer":  # its inputs' names are the keys of a dict
                assert t.name in string_names(trees[node]), \
                    f"{t.name}: gear_visualizer does not name it"
            else:
                assert ("subscribe", t.name) in {(k, n) for k, n, _ in literal[node]}, \
                    f"{t.name}: {node} does not subscribe to it"
    names = [t.name for t in TOPICS]
    assert len(names) == len(set(names)), "a topic listed twice"


def test_the_recorders_default_topics_are_in_the_table():
    # every one, /clock included (sim_plant publishes it, absolute); the recorder's /tf is
    # not a topic it subscribes to: it builds /tf from gear/transforms into the bag
    names = {t.name for t in TOPICS}
    assert set(DEFAULT_BAG_TOPICS) <= names, set(DEFAULT_BAG_TOPICS) - names
    listed = {t.name for t in TOPICS if "bag_recorder" in t.subscribers}
    assert listed == set(DEFAULT_BAG_TOPICS)


def test_the_topic_module_starts_no_ros():
    import rclpy

    assert not rclpy.ok()  # importing rlg_nodes.ros.topics (above) initialised nothing
