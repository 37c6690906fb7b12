"""The generated documentation blocks are up to date, and the CI runs the README's test command."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_generated_tables_are_current():
    proc = subprocess.run([sys.executable, str(ROOT / "docs" / "generate.py"), "--check"], capture_output=True,
                          text=True, check=False)
    assert proc.returncode == 0, proc.stdout + proc.stderr


def test_readme_opens_with_the_two_commands():
    text = (ROOT / "README.md").read_text()
    run_at, test_at = text.index("<!-- run-command -->"), text.index("<!-- test-command -->")
    assert run_at < test_at < text.index("## What it reproduces")
    assert "build_fmu.py" in text[run_at:test_at] and "harness run" in text[run_at:test_at]
    assert "pytest" in text[test_at:text.index("```\n", test_at + 30)]
    assert "test-command" in (ROOT / ".ci" / "run").read_text()
