"""Every ``haoi`` command in the README's shell blocks is a valid command line of this haoi."""

from __future__ import annotations

import re
import shlex
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def readme_commands() -> list[str]:
    """The ``haoi ...`` lines of the README's bash blocks (continuations joined, comments cut)."""
    text = (ROOT / "README.md").read_text()
    out = []
    for block in re.findall(r"```bash\n(.*?)```", text, flags=re.S):
        for line in block.replace("\\\n", " ").splitlines():
            line = line.strip()
            if line.startswith("haoi "):
                out.append(shlex.split(line, comments=True))
    return out


def test_the_readme_has_its_main_command_first():
    cmds = readme_commands()
    assert cmds[0][:2] == ["haoi", "demo"]
    assert len(cmds) >= 15


@pytest.mark.parametrize("argv", readme_commands(), ids=lambda a: " ".join(a[:3]))
def test_readme_command_parses(argv):
    from haoi_envs.cli.main import build_parser

    args = build_parser().parse_args(argv[1:])
    assert callable(args.func)
