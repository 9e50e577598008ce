"""The documentation stands alone: its links resolve, nothing refers outside the repository,
the README stays short, and CI runs the README's test command."""
import io
import re
import tokenize
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
PAGES = [README, *sorted((ROOT / "docs").glob("*.md"))]

# A Markdown document named in a tracked file: "docs/model.md", "../README.md", "README.md".
# In Python files only strings and comments are read (``fmu.md`` there is an attribute).
MD_NAME = re.compile(r"(?<![\w/.-])((?:\.\.?/)*[\w-]+(?:/[\w-]+)*\.md)(?![\w.(\[])")
# A relative path that climbs out of its folder: "../x", "../../y/z".
UP_PATH = re.compile(r"(?<![\w./])((?:\.\./)+[\w][\w./-]*)")
# The Markdown files the project writes into run folders (named in its docs and code, not tracked).
WRITTEN_MD = ("report.md", "decay_table.md", "robustness.md")

# [text](target) and ![alt](target); a target ends at whitespace or ')'.
LINK = re.compile(r"!?\[[^\]]*\]\(\s*<?([^)\s>]+)>?(?:\s+\"[^\"]*\")?\s*\)")
FENCE = re.compile(r"^(```|~~~)")


def markdown_links(text: str) -> list[str]:
    """Return the link targets of a Markdown text, outside fenced code blocks and inline code.

    Parameters
    ----------
    text : str
        The Markdown source.

    Returns
    -------
    list of str
        Every link or image target, in order of appearance.
    """
    targets, in_fence = [], False
    for line in text.splitlines():
        if FENCE.match(line.strip()):
            in_fence = not in_fence
            continue
        if not in_fence:
            targets += LINK.findall(re.sub(r"`[^`]*`", "", line))
    return targets


def heading_anchors(text: str) -> set[str]:
    """Return the anchors GitHub gives the headings of a Markdown text.

    Parameters
    ----------
    text : str
        The Markdown source.

    Returns
    -------
    set of str
        Lower case, punctuation other than ``-`` and ``_`` removed, spaces as ``-``; a repeated
        heading gets ``-1``, ``-2``, ... as GitHub numbers them.
    """
    anchors, seen, in_fence = set(), {}, False
    for line in text.splitlines():
        if FENCE.match(line.strip()):
            in_fence = not in_fence
            continue
        match = re.match(r"#{1,6}\s+(.*?)\s*#*\s*$", line)
        if in_fence or not match:
            continue
        slug = re.sub(r"[^\w\- ]", "", match.group(1).strip().lower()).replace(" ", "-")
        count = seen.get(slug, 0)
        seen[slug] = count + 1
        anchors.add(slug if count == 0 else f"{slug}-{count}")
    return anchors


def test_the_link_helpers_find_links_and_anchors():
    text = ("# Model §2 The plant, eqs. (1)-(5)\n[a](docs/model.md#y) ![b](fig.png) `[c](no.txt)`\n"
            "```\n[d](no.txt)\n# not a heading\n```\n## Again\n## Again\n")
    assert markdown_links(text) == ["docs/model.md#y", "fig.png"]
    assert heading_anchors(text) == {"model-2-the-plant-eqs-1-5", "again", "again-1"}


@pytest.mark.parametrize("page", PAGES, ids=lambda p: str(p.relative_to(ROOT)))
def test_every_relative_link_resolves(page):
    """Every relative link of a page names an existing file in the repository, and a heading there.

    Parameters
    ----------
    page : Path
        README.md or a page of docs/.
    """
    broken = []
    for target in markdown_links(page.read_text(encoding="utf-8")):
        if re.match(r"[a-z][a-z0-9+.-]*:", target) or target.startswith("//"):
            continue                                   # http:, https:, mailto: ...
        path, _, fragment = target.partition("#")
        file = (page.parent / path).resolve() if path else page
        if not file.exists():
            broken.append(f"{target}: no file {file}")
        elif ROOT not in file.parents:
            broken.append(f"{target}: outside the repository")
        elif fragment and file.suffix == ".md" and fragment not in heading_anchors(file.read_text(encoding="utf-8")):
            broken.append(f"{target}: no heading '#{fragment}' in {file.relative_to(ROOT)}")
    assert not broken, f"{page.relative_to(ROOT)}: broken links:\n" + "\n".join(broken)


def tracked_files() -> list[Path]:
    """Return the files git tracks in the repository (an empty list outside a git checkout).

    Returns
    -------
    list of Path
        Absolute paths of the tracked files that exist in the work tree.
    """
    try:
        out = subprocess.run(["git", "ls-files", "-z"], cwd=ROOT, capture_output=True, check=True).stdout
    except (OSError, subprocess.CalledProcessError):
        return []
    return [ROOT / name for name in out.decode().split("\0") if name and (ROOT / name).is_file()]


def _prose_lines(file: Path, text: str) -> list[tuple[int, str]]:
    """(line number, text) to read: every line, or in a Python file its strings and comments."""
    if file.suffix != ".py":
        return list(enumerate(text.splitlines(), 1))
    try:
        tokens = list(tokenize.generate_tokens(io.StringIO(text).readline))
    except (tokenize.TokenError, SyntaxError):
        return list(enumerate(text.splitlines(), 1))
    return [(tok.start[0], tok.string) for tok in tokens if tok.type in (tokenize.STRING, tokenize.COMMENT)]


def outside_references(file: Path, text: str, markdown_files: set[str]) -> list[str]:
    """Return what ``text`` (the content of ``file``) names that a user of the repository cannot open.

    Parameters
    ----------
    file : Path
        The tracked file the text is from; relative paths are resolved from its folder.
    text : str
        Its content.
    markdown_files : set of str
        The names of the Markdown files of the repository (``"model.md"``, ...).

    Returns
    -------
    list of str
        ``"line: name"`` for every Markdown document that is neither in the repository nor one
        the project writes (``WRITTEN_MD``), and, in Markdown and TOML files (whose paths a user
        follows), every ``../`` path that leads out of the repository or to nothing in it.
    """
    found = []
    follow_paths = file.suffix in (".md", ".toml")
    for number, line in _prose_lines(file, text):
        for name in MD_NAME.findall(line):
            if Path(name).name not in markdown_files and Path(name).name not in WRITTEN_MD:
                found.append(f"{number}: {name}")
        if follow_paths:
            for path in UP_PATH.findall(line):
                target = (file.parent / path.rstrip("./")).resolve()
                if not (target.is_relative_to(ROOT) and target.exists()):
                    found.append(f"{number}: {path}")
    return found


def test_the_outside_reference_check_finds_what_a_user_cannot_open():
    known = {"README.md", "model.md"}
    page = ROOT / "docs" / "page.md"
    text = ("see docs/model.md and README.md\n"
            "see the working notes in notes/design-notes.md\n"         # not in the repository
            "`fmu.md.modelVariables`, report.md of a run\n"              # an attribute, a written file
            "[up](../README.md) and ../../elsewhere/spec\n"             # inside, then outside
            "the notes in ../notes/ are not here\n")                     # inside the root, but absent
    assert outside_references(page, text, known) == ["2: notes/design-notes.md", "4: ../../elsewhere/spec",
                                                      "5: ../notes/"]
    assert outside_references(ROOT / "tests" / "t.py", "../../elsewhere/spec\n", known) == []
    code = 'fmu.md = read(path)  # see notes/design-notes.md\nprint(fmu.md)\n'
    assert outside_references(ROOT / "tests" / "t.py", code, known) == ["1: notes/design-notes.md"]


def test_no_file_refers_outside_the_repository():
    files = tracked_files()
    if not files:
        pytest.skip("not a git checkout: git ls-files lists nothing")
    markdown_files = {f.name for f in files if f.suffix == ".md"}
    this = Path(__file__).resolve()
    found = []
    for file in files:
        if file.resolve() == this:
            continue            # its toy texts name missing documents on purpose (and nothing outside)
        try:
            text = file.read_text(encoding="utf-8")
        except (UnicodeDecodeError, OSError):
            continue                                   # binary files: figures, FMU fixtures
        found += [f"{file.relative_to(ROOT)}:{where}" for where in outside_references(file, text, markdown_files)]
    assert not found, "references to files outside the repository:\n" + "\n".join(found)


def test_the_markdown_files_the_project_writes_are_written_by_it():
    """``WRITTEN_MD`` may only hold names the orchestrator really writes (a string in its code)."""
    code = "\n".join(p.read_text(encoding="utf-8") for p in (ROOT / "orchestrator").rglob("*.py"))
    missing = [name for name in WRITTEN_MD if f'"{name}"' not in code]
    assert not missing, f"not written by orchestrator/: {missing}"


def test_readme_is_short():
    lines = README.read_text(encoding="utf-8").count("\n")
    assert lines <= 160, f"README.md has {lines} lines; at most 160 (move details into docs/)"


def readme_test_command() -> str:
    """Return the README's test command: the Quick start line that runs pytest.

    Returns
    -------
    str
        The one line of the README's first ``sh`` block that ends in ``python3 -m pytest``.
    """
    text = README.read_text(encoding="utf-8")
    block = re.search(r"## Quick start.*?```sh\n(.*?)```", text, re.S)
    assert block, "README.md: no ```sh block under '## Quick start'"
    commands = [line for line in block.group(1).splitlines() if line.rstrip().endswith("python3 -m pytest")]
    assert len(commands) == 1, f"README.md Quick start: expected one line ending in 'python3 -m pytest', got {commands}"
    return commands[0].strip()


def test_ci_runs_the_readme_test_command_verbatim():
    command = readme_test_command()
    assert "venv" in command, "the README test command must create or reuse a virtual environment (PEP 668)"
    ci = (ROOT / ".ci" / "run").read_text(encoding="utf-8")
    ci_lines = [line.strip() for line in ci.splitlines() if not line.lstrip().startswith("#")]
    # the command itself, nothing added but an "|| exit" that stops the script when it fails
    exact = re.compile(re.escape(command) + r"(\s*\|\|\s*exit(\s+\d+)?)?")
    assert any(exact.fullmatch(line) for line in ci_lines), (
        f".ci/run does not run the README test command verbatim:\n  {command}")


def test_quick_start_commands_create_or_reuse_a_venv_and_use_python3():
    text = README.read_text(encoding="utf-8")
    block = re.search(r"## Quick start.*?```sh\n(.*?)```", text, re.S).group(1)
    lines = [line for line in block.splitlines() if line.strip()]
    assert len(lines) == 2
    for line in lines:
        assert line.startswith("[ -d .venv ] || python3 -m venv .venv && . .venv/bin/activate && "), line
        assert re.search(r"(^|&& )(python|pip) ", line) is None, f"use python3 -m ...: {line}"
