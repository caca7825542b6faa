"""The set-up scripts fail with a clear message, not a traceback, when a tool is missing."""

import os
import shutil
import subprocess
from pathlib import Path

import pytest

from conftest import WS_ROOT


def check_tools(tmp_path: Path, tools: dict[str, str]) -> subprocess.CompletedProcess:
    bin_dir = tmp_path / "bin"
    bin_dir.mkdir()
    for name, target in tools.items():
        (bin_dir / name).symlink_to(target)
    for name in ("dirname", "cat", "sha256sum", "cut", "bash"):
        (bin_dir / name).symlink_to(subprocess.check_output(["which", name], text=True).strip())
    return subprocess.run(
        ["bash", "-c", f"source {WS_ROOT}/scripts/env.sh && _check_tools && echo OK"],
        capture_output=True, text=True,
        env={"PATH": str(bin_dir), "HOME": os.environ.get("HOME", "/tmp")},
    )


def real(name):
    return subprocess.check_output(["which", name], text=True).strip()


def test_all_tools_present(tmp_path):
    result = check_tools(tmp_path, {"python3": real("python3.11"), "cmake": real("cmake"),
                                    "g++": real("g++")})
    assert result.stdout.strip() == "OK", result.stderr


@pytest.mark.parametrize(
    "missing,message",
    [("cmake", "cmake is required"), ("g++", "C++ compiler is required")],
)
def test_missing_tool(tmp_path, missing, message):
    tools = {"python3": real("python3.11"), "cmake": real("cmake"), "g++": real("g++")}
    del tools[missing]
    result = check_tools(tmp_path, tools)
    assert result.returncode == 1 and message in result.stderr


def test_wrong_python(tmp_path):
    fake = tmp_path / "python3.10"
    fake.write_text("#!/bin/sh\n[ \"$1\" = --version ] && echo 'Python 3.10.0'; exit 1\n")
    fake.chmod(0o755)
    result = check_tools(tmp_path, {"python3": str(fake), "cmake": real("cmake"),
                                    "g++": real("g++")})
    assert result.returncode == 1
    assert "Python 3.11 is required" in result.stderr and "3.10.0" in result.stderr


@pytest.mark.parametrize("script", ["setup.sh", "demo.sh", "test.sh"])
def test_help(script):
    result = subprocess.run([str(WS_ROOT / "scripts" / script), "--help"],
                            capture_output=True, text=True, timeout=30)
    assert result.returncode == 0 and len(result.stdout.splitlines()) >= 2


def test_demo_rejects_bad_arguments():
    result = subprocess.run([str(WS_ROOT / "scripts" / "demo.sh"), "--episodes", "zero"],
                            capture_output=True, text=True, timeout=30)
    assert result.returncode == 1 and "--episodes must be a positive integer" in result.stderr


def test_unreachable_package_index(tmp_path):
    """A copy of the scripts, with pip pointed at a closed local port."""
    shutil.copytree(WS_ROOT / "scripts", tmp_path / "scripts")
    shutil.copytree(WS_ROOT / "requirements", tmp_path / "requirements")
    env = dict(os.environ)
    for key in [k for k in env if k.startswith(("PIP_", "VIRTUAL_ENV"))]:
        del env[key]
    env.update({"PIP_CONFIG_FILE": "/dev/null", "PIP_INDEX_URL": "http://127.0.0.1:9/simple",
                "PIP_FIND_LINKS": "", "PIP_EXTRA_INDEX_URL": ""})
    result = subprocess.run([str(tmp_path / "scripts" / "setup.sh")], capture_output=True,
                            text=True, env=env, timeout=300)
    assert result.returncode == 1
    assert "pip could not reach the package index" in result.stderr
    assert "Traceback" not in result.stderr
