"""ruff (pycodestyle, pyflakes, import order, pep257 docstrings, bugbear) over all Python."""

import subprocess
import sys

from conftest import WS_ROOT


def test_ruff_clean():
    result = subprocess.run(
        [sys.executable, "-m", "ruff", "check", "--no-cache", str(WS_ROOT)],
        capture_output=True, text=True, cwd=WS_ROOT,
    )
    assert result.returncode == 0, result.stdout + result.stderr
