"""The documentation describes the code: every scenario field, plain
``--help`` texts, and figures that the quoted commands reproduce."""

import argparse
import dataclasses
import json
import re
import shlex
import subprocess
import typing
from pathlib import Path

import pytest

from thor_drake import cli
from thor_drake.scenario import Scenario

REPO = Path(__file__).resolve().parent.parent


# --------------------------------------------------------------------------
# docs/scenarios.md: every field of every reachable config class.
# --------------------------------------------------------------------------

def _config_classes(root):
    """Every dataclass reachable from ``root`` through field types,
    including each member of a tagged union, Optional and list fields."""
    found, todo = [], [root]
    while todo:
        cls = todo.pop()
        if cls in found:
            continue
        found.append(cls)
        hints = typing.get_type_hints(cls)
        for f in dataclasses.fields(cls):
            stack = [hints[f.name]]
            while stack:
                tp = stack.pop()
                stack.extend(typing.get_args(tp))
                if dataclasses.is_dataclass(tp):
                    todo.append(tp)
    return found


def _documented_fields(markdown):
    """{class name: {field: meaning}} from the reference's tables."""
    out, current = {}, None
    for line in markdown.splitlines():
        head = re.match(r"^## `(\w+)`", line)
        if head:
            current = out.setdefault(head.group(1), {})
            continue
        row = re.match(r"^\| `(\w+)` \|(.*)\|$", line)
        if row and current is not None:
            cells = re.split(r"(?<!\\)\|", row.group(2))
            current[row.group(1)] = cells[-1].strip()
    return out


def test_walk_reaches_union_members():
    """The walk below sees through tagged unions and Optional."""
    names = {c.__name__ for c in _config_classes(Scenario)}
    assert {"Cement", "Grass", "SeaActuation", "SeaConfig", "WholeBodyQp",
            "Stand", "Walk", "Push", "JointGains"} <= names


def test_every_scenario_field_is_described():
    documented = _documented_fields(
        (REPO / "docs" / "scenarios.md").read_text())
    missing = []
    for cls in _config_classes(Scenario):
        table = documented.get(cls.__name__)
        if table is None:
            missing.append(f"{cls.__name__} (no section)")
            continue
        for f in dataclasses.fields(cls):
            if not table.get(f.name):
                missing.append(f"{cls.__name__}.{f.name}")
    assert not missing, "undocumented fields: " + ", ".join(missing)


# --------------------------------------------------------------------------
# --help: argparse prints descriptions verbatim, so no reST markup.
# --------------------------------------------------------------------------

RST = re.compile(r"``|:(?:class|func|mod|meth|attr|data|ref):|^\s*\.\. ",
                 re.M)


def _parsers(parser, name="thor-drake"):
    yield name, parser
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for sub_name, sub in action.choices.items():
                yield from _parsers(sub, f"{name} {sub_name}")


def test_help_texts_have_no_rst_markup():
    found = [name for name, p in _parsers(cli.make_parser())
             if RST.search(p.format_help())]
    assert not found, f"reST markup in --help of: {found}"


def test_rst_check_catches_markup():
    assert RST.search("Runs ``sea bode``.")
    assert RST.search("See :class:`Scenario`.")
    assert not RST.search("Runs 'sea bode' (eq. 2.16).")


# --------------------------------------------------------------------------
# Docs, comments and docstrings speak of the project only.
# --------------------------------------------------------------------------

FORBIDDEN = [r"\bthe issue\b", r"\bissue \d", r"\bthe " + "Foundation",
             "PYDRAKE" + "_NOTES", r"\bCEO\b", r"\bsession\b"]


def test_repo_text_speaks_of_the_project_only():
    files = subprocess.run(["git", "ls-files"], cwd=REPO, check=True,
                           capture_output=True, text=True).stdout.split()
    hits = []
    for name in files:
        if not name.endswith((".py", ".md", ".yaml", ".toml")):
            continue
        path = REPO / name
        if not path.exists():
            continue
        text = path.read_text(errors="replace")
        for pattern in FORBIDDEN:
            for m in re.finditer(pattern, text, re.I):
                line = text.count("\n", 0, m.start()) + 1
                hits.append(f"{name}:{line}: {m.group(0)}")
    assert not hits, "\n".join(hits)


# --------------------------------------------------------------------------
# Quoted commands reproduce the quoted figures (docs/sea.md).
# --------------------------------------------------------------------------

SEA_MD = REPO / "docs" / "sea.md"


def _run_cli(command, capsys):
    argv = shlex.split(command)
    assert argv[0] == "thor-drake"
    assert cli.main(argv[1:]) == 0
    return json.loads(capsys.readouterr().out)


def _table_row(markdown, command):
    rows = [line for line in markdown.splitlines()
            if line.startswith("|") and f"`{command}`" in line]
    assert len(rows) == 1, command
    return rows[0]


def test_sea_bode_figures_match_the_command(capsys):
    text = SEA_MD.read_text()
    command = "thor-drake sea bode --json"
    row = _table_row(text, command)
    omega_n, zeta = re.search(r"\| ([\d.]+) Hz \| ([\d.]+) \|", row).groups()
    out = _run_cli(command, capsys)
    assert f"{out['omega_n_hz']:.2f}" == omega_n
    assert f"{out['zeta']:.3f}" == zeta

    command = "thor-drake sea bode --closed-loop --json"
    row = _table_row(text, command)
    bw, peak, at = re.search(
        r"\| ([\d.]+) Hz \| ([\d.]+) dB at ([\d.]+) Hz \|", row).groups()
    out = _run_cli(command, capsys)
    assert f"{out['bandwidth_hz']:.2f}" == bw
    assert f"{out['peak_db']:.2f}" == peak
    assert f"{out['peak_hz']:.1f}" == at


@pytest.mark.slow
def test_sea_sysid_ten_percent_figure_matches_the_command(capsys):
    """The 10 % amplitude bandwidth (the dissertation's ~30 Hz) comes from
    the command the page quotes, with its --duration."""
    text = " ".join(SEA_MD.read_text().split())
    m = re.search(r"To reproduce the comparison, run `([^`]+)` "
                  r"\(([\d.]+) Hz, ([\d.]+) dB", text)
    assert m, "reproduction command not found in docs/sea.md"
    command, bw, peak = m.groups()
    assert "**%.1f Hz**" % float(bw) in text
    out = _run_cli(command, capsys)
    assert f"{out['bandwidth_hz']:.2f}" == bw
    assert f"{out['peak_db']:.2f}" == peak


# --------------------------------------------------------------------------
# README: the block diagram and the scenario table match what ships.
# --------------------------------------------------------------------------

README = REPO / "README.md"


def _system_types(diagram):
    out = set()
    for system in diagram.GetSystems():
        out.add(type(system).__name__)
        if hasattr(system, "GetSystems"):
            out |= _system_types(system)
    return out


def _controller_box():
    """(names drawn as always wired, names drawn as optional)."""
    text = README.read_text()
    block = text[text.index("```\n scenario YAML"):]
    block = block[:block.index("```", 4)]
    box = block[block.index("controller: !WholeBodyQp"):]
    box = box[box.index("\n") + 1:box.index("\n +---")]
    camel = r"\b[A-Z][a-z]+(?:[A-Z][a-z]+)+\b"
    always, optional = set(), set()
    for line in box.splitlines():
        names = set(re.findall(camel, line))
        (optional if "[" in line else always).update(names)
    return always, optional


def test_readme_controller_box_is_what_the_scenarios_wire():
    from thor_drake.builder import build_diagram
    from thor_drake.scenario import load_scenario

    always, optional = _controller_box()
    behaviors = {"StandBehavior", "StepBehavior"}
    assert {"StateEstimator", "WholeBodyController"} | behaviors <= always
    always -= behaviors
    built = _system_types(build_diagram(load_scenario(
        REPO / "diagrams" / "stand_double.yaml")).diagram)
    assert always | {"StandBehavior"} <= built, always - built
    walk = _system_types(build_diagram(load_scenario(
        REPO / "diagrams" / "walk_cement.yaml")).diagram)
    assert always | {"StepBehavior"} <= walk, always - walk
    assert "StandBehavior" not in walk and "StepBehavior" not in built
    assert not optional & built
    with_setpoints = _system_types(build_diagram(load_scenario(
        REPO / "diagrams" / "stand_double.yaml",
        overrides=("controller.setpoints={}",))).diagram)
    assert optional <= with_setpoints, optional - with_setpoints


def test_readme_lists_every_scenario():
    text = README.read_text()
    table = text[text.index("Scenarios in `diagrams/`"):]
    table = table[:table.index("\n\n", table.index("|"))]
    for path in sorted((REPO / "diagrams").glob("*.yaml")):
        assert f"`{path.name}`" in table, path.name
