"""Every command line in the README and the docs is checked, so that none goes stale (issue 16).

Lines are taken from ``README.md``, ``docs/*.md`` and ``studies/*/README.md``:
fenced ``sh``/``bash``/``console`` blocks, bare fenced blocks whose first word
is a command, and the README's table of commands. Each command (``&&`` chains
split, ``\\`` continuations joined, ``#`` comments dropped) is checked by its
program:

- ``nirsflow``, ``analyse-study``, ``run-trial``, ``run-study``: a synopsis
  (placeholders such as ``FILE``, ``[--workers N]``) must name options the
  command's argparse parser has, with the required ones outside brackets and
  the optional ones inside; a concrete line must parse, and the input files
  it names that belong to the repository must exist;
- ``python scripts/X.py`` / ``benchmarks/X.py``: the file exists and every
  option the line uses is in its ``--help``;
- ``bash scripts/bootstrap.sh``: exists and is valid bash; ``python -m
  pytest -n 2``: pytest-xdist is a test extra; ``git``: not ours.

An unknown program fails the test, so a new kind of line gets a rule. The
README's demo block (a generated recording → ``nirsflow qc`` →
``nirsflow preprocess``) runs for real; the main job (minutes) is covered by
the parse check here and by ``tests/test_study_reproduction.py``.
"""

from __future__ import annotations

import argparse
import re
import shlex
import subprocess
import sys
import tomllib
from dataclasses import dataclass
from functools import cache
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DOC_FILES = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md")),
             *sorted((ROOT / "studies").glob("*/README.md"))]
OUR_COMMANDS = ("nirsflow", "analyse-study", "run-trial", "run-study", "run-session")
_FENCE = re.compile(r"^```(\w*)\n(.*?)^```", re.S | re.M)
_STARTS = re.compile(r"^(\.venv/bin/|bash |python |git |nirsflow|analyse-study|run-trial|run-study|run-session)")


@dataclass(frozen=True)
class Line:
    doc: str
    text: str

    def __str__(self) -> str:
        return f"{self.doc}: {self.text}"


def _commands(block: str) -> list[str]:
    joined = re.sub(r"\\\n\s*", " ", block)
    joined = re.sub(r"\n[ \t]+(?=\[)", " ", joined)  # an indented "[--opt ...]" line continues
    out = []
    for raw in joined.splitlines():
        raw = re.sub(r"(^|\s)#.*$", "", raw).strip()
        out += [c.strip() for c in raw.split("&&") if c.strip()]
    return out


def doc_command_lines() -> list[Line]:
    lines = []
    for path in DOC_FILES:
        text = path.read_text(encoding="utf-8")
        rel = str(path.relative_to(ROOT))
        for m in _FENCE.finditer(text):
            lang, body = m.group(1), m.group(2)
            first = body.strip().splitlines()[0] if body.strip() else ""
            if lang in ("sh", "bash", "console", "shell") or (lang == "" and _STARTS.match(first)):
                lines += [Line(rel, c) for c in _commands(body)]
        if path.name == "README.md" and path.parent == ROOT:  # the table of commands
            for m in re.finditer(r"^\| `([^`]+)` \|", text, re.M):
                if _STARTS.match(m.group(1)):
                    lines.append(Line(rel, m.group(1).replace("\\|", "|")))
    return lines


LINES = doc_command_lines()


def _program(tokens: list[str]) -> tuple[str, list[str]]:
    prog = tokens[0].removeprefix(".venv/bin/")
    return prog, tokens[1:]


_MODULES = {"nirsflow": "cli.nirsflow_cmd", "analyse-study": "cli.analyse_study",
            "run-trial": "cli.run_trial", "run-study": "cli.run_study",
            "run-session": "cli.run_session"}


@cache
def _parser(prog: str, sub: str | None = None) -> argparse.ArgumentParser:
    import importlib

    parser = importlib.import_module(_MODULES[prog]).build_parser()
    if sub is None:
        return parser
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            return action.choices[sub]
    raise KeyError(sub)


def _is_synopsis(args: list[str]) -> bool:
    return any(re.search(r"[\[\]{}|]|^[A-Z][A-Z0-9._]*$|^[A-Z]+\.(toml|mcap|csv|snirf)$", a)
               for a in args)


def _options(parser: argparse.ArgumentParser) -> dict[str, argparse.Action]:
    return {s: a for a in parser._actions for s in a.option_strings}


def _check_synopsis(prog: str, args: list[str], where: Line) -> None:
    sub = None
    if prog == "nirsflow":
        sub, args = args[0], args[1:]
    parser = _parser(prog, sub)
    opts = _options(parser)
    text = " ".join(args)
    depth, required_shown, optional_shown = 0, set(), set()
    for tok in re.findall(r"\[|\]|(?<![\w-])--?[A-Za-z][\w-]*", text):
        if tok == "[":
            depth += 1
        elif tok == "]":
            depth -= 1
        else:
            assert tok in opts, f"{where}: {tok} is not an option of {prog} {sub or ''}"
            (optional_shown if depth > 0 else required_shown).add(opts[tok].dest)
    for dest in required_shown:
        action = next(a for a in opts.values() if a.dest == dest)
        assert action.required, f"{where}: {action.option_strings[0]} is optional: put it in [ ]"
    for a in parser._actions:
        if a.option_strings and a.required:
            assert a.dest in required_shown, f"{where}: required {a.option_strings[0]} missing"


def _check_concrete(prog: str, args: list[str], where: Line) -> None:
    sub = args[0] if prog == "nirsflow" else None
    parser = _parser(prog, None)
    try:
        ns = parser.parse_args(args)
    except SystemExit as err:  # argparse said no
        pytest.fail(f"{where}: does not parse ({err})")
    if prog == "run-study":
        assert (ROOT / ns.study).is_file(), f"{where}: {ns.study} does not exist"
    del sub


def _script_options(script: str) -> set[str]:
    """The options a script's argparse parser declares (read from its source, not run)."""
    import ast

    tree = ast.parse((ROOT / script).read_text(encoding="utf-8"))
    opts = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Call) and getattr(node.func, "attr", "") == "add_argument":
            names = {a.value for a in node.args if isinstance(a, ast.Constant)
                     and isinstance(a.value, str) and a.value.startswith("-")}
            boolean = any(k.arg == "action" and "BooleanOptionalAction" in ast.unparse(k.value)
                          for k in node.keywords)
            opts |= names | ({f"--no-{n[2:]}" for n in names if n.startswith("--")}
                             if boolean else set())
    return opts


def _check_python(args: list[str], where: Line) -> None:
    if args[:2] == ["-m", "pytest"]:
        extras = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"][
            "optional-dependencies"]["test"]
        if "-n" in args:
            assert any(e.startswith("pytest-xdist") for e in extras), where
        return
    script = args[0]
    assert (ROOT / script).is_file(), f"{where}: {script} does not exist"
    assert script.startswith(("scripts/", "benchmarks/")), where
    used = re.findall(r"(?<![\w-])--[a-z][\w-]*", " ".join(args[1:]))
    declared = _script_options(script) if used else set()
    for opt in used:
        assert opt in declared, f"{where}: {script} has no option {opt}"


def _check(line: Line) -> None:
    tokens = shlex.split(line.text.replace("|", " | ") if "[" in line.text else line.text)
    prog, args = _program(tokens)
    if prog in OUR_COMMANDS:
        if _is_synopsis(args):
            _check_synopsis(prog, args, line)
        else:
            _check_concrete(prog, args, line)
    elif prog in ("python", "python3"):
        _check_python(args, line)
    elif prog == "bash":
        assert args == ["scripts/bootstrap.sh"], f"{line}: unknown bash script"
        proc = subprocess.run(["bash", "-n", str(ROOT / args[0])], capture_output=True, text=True)
        assert proc.returncode == 0, proc.stderr
    elif prog == "git":
        assert args[0] in ("diff", "log", "status", "clone"), line
    else:
        pytest.fail(f"{line}: no rule checks the program {prog!r}; add one to {__file__}")


def test_docs_have_command_lines():
    docs = {ln.doc for ln in LINES}
    assert {"README.md", "docs/analysis.md", "docs/glm.md", "docs/preprocessing.md"} <= docs
    assert len(LINES) >= 20


@pytest.mark.parametrize("line", LINES, ids=[f"{ln.doc}:{i}" for i, ln in enumerate(LINES)])
def test_command_line_is_current(line):
    _check(line)


def test_synopsis_check_catches_an_optional_option_shown_as_required():
    """The stale README line of issue 16 (``--events`` is optional) fails the check."""
    with pytest.raises(AssertionError, match="--events is optional"):
        _check(Line("x", "nirsflow glm FILE --events TSV --out betas.csv [--method ols|ar]"))
    with pytest.raises(AssertionError, match="not an option"):
        _check(Line("x", "analyse-study STUDY --out RESULTS [--threads N]"))
    with pytest.raises(pytest.fail.Exception, match="does not parse"):
        _check(Line("x", "run-study studies/quick/study.toml"))  # --out is required


def test_readme_demo_block_runs(tmp_path):
    """The README's one-recording example, as written, in a scratch folder."""
    readme = (ROOT / "README.md").read_text()
    block = next(m.group(2) for m in _FENCE.finditer(readme) if "make_demo_recording" in m.group(2))
    import importlib
    import runpy

    for cmd in _commands(block):
        prog, args = _program(shlex.split(cmd))
        args = [str(tmp_path / a) if a.startswith("out/") else a for a in args]
        if prog == "python":  # in this process: the imports are paid once
            argv, sys.argv = sys.argv, [str(ROOT / args[0]), *args[1:]]
            try:
                runpy.run_path(str(ROOT / args[0]), run_name="__main__")
            except SystemExit as err:
                assert err.code in (0, None), f"{cmd}: exit {err.code}"
            finally:
                sys.argv = argv
        else:
            main = importlib.import_module(_MODULES[prog]).main
            assert main(args) == 0, cmd
    assert (tmp_path / "out" / "demo-preprocessed").is_dir()


def test_stale_lines_of_issue_16_are_fixed():
    readme = (ROOT / "README.md").read_text()
    assert "`nirsflow glm FILE --events" not in readme
    for output in ("trials.csv", "participants/"):
        assert output in readme, output
    analysis = (ROOT / "docs" / "analysis.md").read_text()
    assert "once `AnalysisConfig` carries" not in analysis
    layout = analysis.split("## The study folder", 1)[1].split("```", 2)[1]
    for name in ("study.toml", "dataset_description.json", "participants.tsv"):
        line = next(ln for ln in layout.splitlines() if name in ln)
        assert "optional" in line, line


def test_packaging_is_quiet(tmp_path):
    """The project's metadata builds without setuptools warnings (license as SPDX string)."""
    proc = subprocess.run([sys.executable, "-W", "always", "-c",
                           "from setuptools.config.pyprojecttoml import apply_configuration;"
                           "from setuptools.dist import Distribution;"
                           "d = apply_configuration(Distribution(), 'pyproject.toml');"
                           "d.finalize_options(); print(d.metadata.license_expression)"],
                          cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == "BSD-3-Clause"
    assert "Warning" not in proc.stderr, proc.stderr


def test_real_recordings_travel_with_the_repository():
    """Every recording the tests read is in tests/data/real-fnirs with its origin and licence."""
    data = ROOT / "tests" / "data" / "real-fnirs"
    readme = (data / "README.md").read_text()
    origin = readme.split("## Origin and licence", 1)[1].split("##", 1)[0]
    listed = re.findall(r"^\| `((?:snirf|nirx)/[^`]+)` \| (\S.*?) \| (\S.*?) \|$", origin, re.M)
    assert len(listed) == 8
    for rel, origin, licence in listed:
        assert (data / rel).exists(), rel
        assert "github.com" in origin or "/" in origin, rel
        assert licence, rel
    used = set(re.findall(r"real_fnirs\s*/\s*\"([^\"]+)\"", "".join(
        p.read_text() for p in (ROOT / "tests").glob("test_*.py"))))
    for rel in used:
        assert (data / rel).exists(), rel
    for p in (ROOT / "tests").glob("*.py"):  # nothing reads them from beside the clone
        if p.name in ("conftest.py", Path(__file__).name):
            continue
        assert '"shared" / "data"' not in p.read_text() and "shared/data" not in p.read_text(), p
