"""MkDocs hooks of the docs site (``hooks`` in mkdocs.yml): the command-line reference.

The page ``reference/cli.md`` is not a file in the repository: :func:`on_files` writes it
at every build from the parser itself (:func:`twin.cli.parser.build_parser`), so it cannot
drift from the command.  It lists every subcommand and every argument with its help, and
an example of each argument from :data:`EXAMPLES`.  An argument without an example, or an
example the parser refuses, fails the build (``mkdocs build`` stops with the reason), so a
new option needs its line in :data:`EXAMPLES` below.

An example is a whole command line (``twin ...``) or a fragment that is added to the
subcommand's first example (the ``""`` key, the shortest command that runs); an argument
without an entry for its subcommand is shown by that first example if it is in it (a
positional, a required option), else by the fragment of :data:`SHARED`.  Examples are
checked with argument types off (a file an example names need not exist), so options,
choices, required and exclusive arguments are all checked.
"""

from __future__ import annotations

import argparse
import contextlib
import html
import io
import re
import shlex
from functools import cache

from mkdocs.config.defaults import MkDocsConfig
from mkdocs.exceptions import PluginError
from mkdocs.structure.files import File, Files
from mkdocs.structure.pages import Page

#: Where the page is in the site (the nav's "Command line").
CLI_PAGE = "reference/cli.md"

#: Fragments of the options several subcommands share, added to the subcommand's base.
SHARED = {
    "--set": "--set payload_mass=0.5",
    "--fault": "--fault motor_loss@2.0",
    "--plant": "--plant plant.toml",
    "--duration": "--duration 2",
    "--seed": "--seed 3",
    "--json": "--json out.json",
    "--npz": "--npz log.npz",
    "--rrd": "--rrd run.rrd",
    "--overwrite": "--overwrite",
    "--spin-us": "--spin-us 0",
    "--debug": "--debug",
}

#: Per subcommand: its base example (``""``) and each argument's example (an option string,
#: or a positional's name), a whole ``twin ...`` line or a fragment added to the base.
EXAMPLES: dict[str, dict[str, str]] = {
    "twin": {
        "": "twin --help",
        "--version": "twin --version",
        "--debug": "twin --debug run tracking --controller coupled_pd.py:CoupledPD",
    },
    "list": {"": "twin list"},
    "run": {
        "": "twin run tracking",
        "scenario": "twin run step",
        "--controller": "twin run tracking --controller coupled_pd.py:CoupledPD --controller smc",
        "--set": "--set ctrl.lam=20 --set payload_mass=0.5",
        "--arm": "twin run coupling --arm planar-3r",
        "--payload-mass": "twin run payload --payload-mass 0.5",
        "--ideal": "--ideal",
        "--controller-timeout": "--controller coupled_pd.py:CoupledPD --controller-timeout 0.01",
        "--target": "twin run position --target elbow=45 --target shoulder=30",
        "--target-elbow": "twin run step --target-elbow 45",
        "--target-shoulder": "twin run position --target-shoulder 30",
        "--json": "--json run.json",
        "--npz": "--npz run.npz",
    },
    "reproduce": {
        "": "twin reproduce",
        "--out": "--out results",
        "--json": "--json claims.json",
        "--overwrite": "--out results --overwrite",
    },
    "sweep": {
        "": "twin sweep tracking --grid payload_mass=0,0.5,1 --out s1",
        "--file": "twin sweep --file sweep.toml --out s2",
        "--controller": "--controller coupled_pd.py:CoupledPD --controller smc",
        "--grid": "twin sweep tracking --grid friction_coulomb=0,2,4 --grid ctrl.kd=10,20,40 "
        "--out s3",
        "--samples": "twin sweep payload --samples 30 --range payload_mass=0:1.5 --out mc",
        "--range": "twin sweep tracking --samples 50 --range payload_mass=0:1.5 "
        "--range friction_coulomb=0:1 --out mc2",
        "--set": "--set friction_coulomb=0.6",
        "--arm": "twin sweep coupling --arm planar-3r --grid payload_mass=0,0.5 --out s3r",
        "--chunk": "--chunk 16",
        "--ideal": "--ideal",
        "--resume": "--resume",
        "--force": "--force",
        "--dry-run": "--dry-run",
        "--engine": "--engine ray",
        "--address": "--engine ray --address HEAD_IP:6379",
    },
    "score": {
        "": "twin score --quick --out card",
        "--controller": "twin score --controller coupled_pd.py:CoupledPD --controller smc "
        "--out mine",
        "--scenario": "twin score --scenario position --quick --out pos",
        "--set": "twin score --controller smc --set ctrl.lam=20 --out lam20",
        "--arm": "--arm paper-vertical",
        "--tolerance": "twin score --scenario step --tolerance 0.5 --out strict",
    },
    "export-log": {
        "": "twin export-log tracking --out free.csv",
        "scenario": "twin export-log coupling --out coupling.csv",
        "--controller": "--controller ctc",
        "--set": "--set payload_mass=0.25",
        "--arm": "twin export-log coupling --arm planar-3r --out 3r.csv",
        "--duration": "--duration 6",
    },
    "replay": {
        "": "twin replay free.csv",
        "logs": "twin replay free.csv brake.csv",
        "--set": "--set q0=0.2",
        "--json": "--json replay.json",
        "--rrd": "--rrd replay.rrd",
        "--arm": "twin replay 3r.csv --arm my_arm.toml",
    },
    "calibrate": {
        "": "twin calibrate free.csv --fit payload_mass",
        "logs": "twin calibrate free.csv brake.csv --fit payload_mass",
        "--arm": "twin calibrate 3r.csv --arm planar-3r --fit link3.mass_scale",
        "--fit": "twin calibrate free.csv --fit payload_mass,friction_coulomb,friction_viscous",
        "--holdout": "--holdout 0.5",
        "--set": "--set q0=0.2",
        "--json": "--json cal.json",
        "--rrd": "--rrd cal.rrd",
        "--out": "--out plant.toml",
    },
    "report": {"": "twin report --out figures"},
    "arm": {
        "": "twin arm planar-3r",
        "--mjcf": "--mjcf planar-3r.xml",
        "--json": "--json arm.json",
    },
    "serve": {
        "": "twin serve tracking",
        "scenario": "twin serve step",
        "--arm": "twin serve coupling --arm planar-3r",
        "--listen": "--listen 127.0.0.1:5555",
        "--mode": "--mode realtime",
        "--timeout": "--timeout 5",
        "--connect-timeout": "--connect-timeout 10",
        "--locked-at-start": "--locked-at-start",
        "--json": "--json sil.json",
        "--log": "--log rig.csv",
    },
    "sil-client": {
        "": "twin sil-client 127.0.0.1:5555 --controller smc",
        "--scenario": "twin sil-client 127.0.0.1:5555 --controller ctc --scenario step",
        "--set": "--set ctrl.lam=20",
        "--arm": "twin sil-client 127.0.0.1:5555 --controller pulse --arm planar-3r",
        "--duration": "--duration 10",
        "--timeout": "--timeout 5",
        "--npz": "--npz computer.npz",
    },
    "view": {"": "twin view run.rrd"},
}


def on_files(files: Files, config: MkDocsConfig) -> Files:
    """Adds the generated command-line reference to the site's files."""
    files.append(File.generated(config, CLI_PAGE, content=cli_reference()))
    return files


#: A list item at the margin: ``- text``, ``* text``, ``1. text``.
LIST_ITEM = re.compile(r"([-*]|[0-9]+\.) ")
#: A page named in the text as the repository sees it, ``docs/arms.md`` (or in code quotes).
MENTION = re.compile(r"(`?)\bdocs/([a-z0-9-]+\.md)\1(?![\w/])")


def on_page_markdown(markdown: str, page: Page, config: MkDocsConfig, files: Files) -> str:
    """The pages as the forge reads them: path mentions link, lists start without a gap.

    The pages are read on the forge too, where they name each other by their paths
    (``docs/arms.md``): on the site those names link to the page.  The forge starts a list
    right under a paragraph's last line; Python-Markdown needs a blank line there, which is
    added.  Code (fenced or indented blocks) is left as it is.
    """
    up = "../" * page.file.src_uri.count("/")
    pages = {f.src_uri for f in files.documentation_pages()}

    def link(found: re.Match) -> str:
        name = found.group(2)
        if name not in pages:
            return found.group(0)
        return f"[{found.group(0)}]({up}{name})"

    out, fenced = [], False
    for line in markdown.split("\n"):
        if line.lstrip().startswith("```"):
            fenced = not fenced
        elif not fenced and not line.startswith("    "):
            line = MENTION.sub(link, line)
            if LIST_ITEM.match(line) and out and out[-1].strip() and not out[-1][:1].isspace():
                if not LIST_ITEM.match(out[-1]):
                    out.append("")  # the forge starts a list here; Python-Markdown wants a gap
        out.append(line)
    return "\n".join(out)


def subcommands(parser: argparse.ArgumentParser) -> dict[str, tuple[argparse.ArgumentParser, str]]:
    """Each subcommand of ``parser``: its name -> (its parser, its one-line help)."""
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            helps = {a.dest: a.help or "" for a in action._choices_actions}
            return {name: (sub, helps.get(name, "")) for name, sub in action.choices.items()}
    return {}


def arguments(parser: argparse.ArgumentParser) -> list[argparse.Action]:
    """The arguments of ``parser`` a user gives (not ``--help``, not the subcommands)."""
    skip = (argparse._HelpAction, argparse._SubParsersAction)
    return [a for a in parser._actions if not isinstance(a, skip)]


def key(action: argparse.Action) -> str:
    """The argument's key in :data:`EXAMPLES`: its long option string, or its name."""
    if not action.option_strings:
        return action.dest
    return max(action.option_strings, key=len)


def example(command: str, action: argparse.Action | None) -> str:
    """The example of ``action`` (None: the subcommand's own) as a whole command line.

    Raises:
        PluginError: The argument has no example.
    """
    table = EXAMPLES.get(command, {})
    if action is None:
        text = table.get("")
    else:
        name, base = key(action), table.get("", "")
        given = not action.option_strings or name in base.split()  # the base shows it
        text = table.get(name, base if given else SHARED.get(name))
    if text is None or "" not in table:
        what = "the subcommand" if action is None else f"argument {key(action)!r}"
        raise PluginError(
            f"docs/hooks.py: no example for {what} of {program(command)!r}: add it to EXAMPLES"
        )
    return text if text.startswith("twin") else f"{table['']} {text}"


def program(command: str) -> str:
    """``twin COMMAND``, or ``twin`` for the options of ``twin`` itself."""
    return "twin" if command == "twin" else f"twin {command}"


def check(line: str) -> None:
    """``line`` parses with the ``twin`` parser, argument types off.

    Raises:
        PluginError: The parser refuses it (the reason is its error line).
    """
    parser = _untyped_parser()
    words = shlex.split(line)[1:]
    if words in (["--help"], ["--version"]):  # they print and exit
        return
    err = io.StringIO()
    try:
        with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
            parser.parse_args(words)
    except SystemExit:
        raise PluginError(f"docs/hooks.py: the example {line!r} fails: {err.getvalue()}") from None


@cache
def _untyped_parser() -> argparse.ArgumentParser:
    """The ``twin`` parser with every argument's type off (no file is opened)."""
    from twin.cli.parser import build_parser

    parser = build_parser()
    for sub in [parser, *(s for s, _ in subcommands(parser).values())]:
        for action in sub._actions:
            action.type = None
    return parser


def cell(text: str) -> str:
    """``text`` as it reads, in a Markdown table cell.

    HTML-escaped, and no character Markdown would take as a cell's end, a link, emphasis or
    code.
    """
    marks = {"|": "&#124;", "[": "&#91;", "]": "&#93;", "*": "&#42;", "_": "&#95;", "`": "&#96;"}
    return "".join(marks.get(c, c) for c in html.escape(text, quote=False))


def code(text: str) -> str:
    """``text`` as inline code in a table cell."""
    return f"<code>{cell(text)}</code>"


def _formatter(parser: argparse.ArgumentParser) -> argparse.HelpFormatter:
    """A help formatter of a fixed width (the page does not depend on the terminal)."""
    return argparse.HelpFormatter(parser.prog, width=88)


def command_section(name: str, parser: argparse.ArgumentParser, summary: str) -> list[str]:
    """The section of one subcommand: summary, usage, an example, its arguments' table."""
    fmt = _formatter(parser)
    fmt.add_usage(parser.usage, parser._actions, parser._mutually_exclusive_groups)
    base = example(name, None)
    check(base)
    out = [
        f"## twin {name} {{#{name}}}",
        "",
        f"{summary[:1].upper()}{summary[1:]}." if summary else "",
        "",
        "```text",
        fmt.format_help().strip(),
        "```",
        "",
        "For example:",
        "",
        "```sh",
        base,
        "```",
        "",
    ]
    if arguments(parser):
        out += ["| argument | what, and an example |", "| --- | --- |"]
    for action in arguments(parser):
        line = example(name, action)
        check(line)
        words = _formatter(parser)._format_action_invocation(action)
        if action.option_strings and action.required:
            words += " (required)"
        what = _formatter(parser)._expand_help(action) if action.help else ""
        out.append(f"| {code(words)} | {cell(what)}<br>{code(line)} |")
    return [*out, ""]


def cli_reference() -> str:
    """The whole page: an index of the subcommands, then a section of each."""
    from twin.cli.parser import build_parser

    parser = build_parser()
    commands = subcommands(parser)
    lines = [
        "# Command-line reference",
        "",
        "Every subcommand of `twin` and every argument, with its help as `twin COMMAND "
        "--help` prints it and an example. This page is generated from the parser "
        "(`twin.cli.parser.build_parser`) at every build of the site (`docs/hooks.py`), "
        "and every example on it is checked against the parser then.",
        "",
        "Exit status of every command: 0 done; 1 the simulation failed (what was computed "
        "is written) or an internal error; 2 bad usage (one line, "
        "`twin COMMAND: error: ...`); 3 an output could not be written; 130 interrupted; "
        "143 terminated.",
        "",
        "| command | what |",
        "| --- | --- |",
    ]
    lines += [f"| [`twin {n}`](#{n}) | {cell(h)} |" for n, (_, h) in commands.items()]
    for action in arguments(parser):
        check(example("twin", action))
    top = [
        f"| {code(_formatter(parser)._format_action_invocation(a))} | "
        f"{cell(_formatter(parser)._expand_help(a))}<br>{code(example('twin', a))} |"
        for a in arguments(parser)
        if a.option_strings
    ]
    lines += ["", "Options of `twin` itself:", "", "| option | what, and an example |"]
    lines += ["| --- | --- |", *top, ""]
    for name, (sub, summary) in commands.items():
        lines += command_section(name, sub, summary)
    return "\n".join(lines)
