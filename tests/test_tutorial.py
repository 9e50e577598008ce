"""docs/tutorial.md works as written: its TOML file is written and every command of its sh
blocks is run, in that order, in a fresh folder (stop times shortened to 0.3 s, no figures, the
FMUs of the test session)."""
from __future__ import annotations

import re
import shlex
from pathlib import Path

import pytest

from orchestrator import cli

TUTORIAL = (Path(__file__).resolve().parents[1] / "docs" / "tutorial.md").read_text()
FLYING = {"run", "sweep", "reference", "robustness", "cross-check"}
BUILDING = FLYING | {"export-ssp"}


def _blocks(kind: str) -> list[str]:
    return re.findall(rf"^```{kind}\n(.*?)^```", TUTORIAL, flags=re.M | re.S)


def _commands() -> list[list[str]]:
    commands = []
    for block in _blocks("sh"):
        for line in block.splitlines():
            if line.startswith("python3 -m orchestrator "):
                commands.append(shlex.split(line)[3:])
    return commands


def _shortened(argv: list[str], fmu_dir: Path) -> list[str]:
    argv = list(argv)
    if argv[0] in FLYING:
        if "--stop-time" in argv:
            argv[argv.index("--stop-time") + 1] = "0.3"
        else:
            argv += ["--stop-time", "0.3"]
    if argv[0] in BUILDING:
        argv += ["--no-build", "--fmu-dir", str(fmu_dir)]
    if argv[0] in {"run", "sweep", "reference"}:
        argv.append("--no-plot")             # the figures are tested elsewhere; they cost most of the time
    return argv + ["-q"]


def test_the_tutorial_has_its_parts():
    commands = [argv[0] for argv in _commands()]
    for command in ("run", "sweep", "reference", "compare", "export-ssp", "cross-check"):
        assert command in commands, command
    assert "quadrotor-fmi" in TUTORIAL and "## Glossary" in TUTORIAL
    for symbol in ("p~", "μ1", "t5", "t1%", "λ", "ε1, ε2"):
        assert f"| {symbol} |" in TUTORIAL or f"| {symbol}," in TUTORIAL, symbol


def test_every_command_of_the_tutorial_runs(real_fmus, tmp_path, monkeypatch):
    fmu_dir = next(iter(real_fmus.values())).parent
    monkeypatch.chdir(tmp_path)
    (toml,) = _blocks("toml")
    (tmp_path / "my-variant.toml").write_text(toml)
    for argv in _commands():
        assert cli.main(_shortened(argv, fmu_dir)) == 0, argv
    # what the tutorial says they write
    assert (tmp_path / "runs" / "my-variant" / "summary.csv").is_file()
    assert (tmp_path / "runs" / "eps2-1.5" / "metrics.json").is_file()
    assert (tmp_path / "runs" / "compare" / "paper-ideal-vs-paper-ideal-reference" / "position_difference.png").is_file()
    assert (tmp_path / "runs" / "paper-ideal.ssp").is_file()
