"""The scripts: clear messages instead of tracebacks, --help that changes nothing, unknown
arguments rejected, and the demo failing fast, ending on every kind of domain and on Ctrl-C."""

import hashlib
import os
import re
import shutil
import signal
import subprocess
from pathlib import Path

import pytest

from conftest import WS_ROOT
from rl_agent.registry import AGENTS
from rl_env.registry import ENVIRONMENTS

SCRIPTS = ["setup.sh", "demo.sh", "test.sh", "lock.sh"]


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
    assert "Python 3.11 or 3.12 is required" in result.stderr and "3.10.0" in result.stderr


def tree_digest() -> str:
    """A digest of every file in the work tree that git does not ignore."""
    listed = subprocess.run(["git", "-C", str(WS_ROOT), "ls-files", "-co", "--exclude-standard"],
                            capture_output=True, text=True, check=True).stdout.split()
    digest = hashlib.sha256()
    for name in sorted(listed):
        path = WS_ROOT / name
        digest.update(name.encode() + (path.read_bytes() if path.is_file() else b""))
    return digest.hexdigest()


@pytest.mark.parametrize("script", SCRIPTS)
@pytest.mark.parametrize("flag", ["--help", "-h"])
def test_help_prints_usage_and_changes_nothing(script, flag):
    before = tree_digest()
    result = subprocess.run([str(WS_ROOT / "scripts" / script), flag],
                            capture_output=True, text=True, timeout=30)
    assert result.returncode == 0 and result.stderr == ""
    assert f"Usage: scripts/{script}" in result.stdout
    assert tree_digest() == before


@pytest.mark.parametrize("script", ["setup.sh", "demo.sh", "lock.sh"])
def test_unknown_argument_is_an_error(script):
    before = tree_digest()
    result = subprocess.run([str(WS_ROOT / "scripts" / script), "--frobnicate"],
                            capture_output=True, text=True, timeout=30)
    assert result.returncode == 2
    assert result.stderr.strip().endswith("unknown argument '--frobnicate' (try --help)")
    assert tree_digest() == before


def test_test_script_rejects_an_unknown_package():
    result = subprocess.run([str(WS_ROOT / "scripts" / "test.sh"), "--package", "rl_nope"],
                            capture_output=True, text=True, timeout=30)
    assert result.returncode == 2
    assert "unknown package 'rl_nope'; one of: rl_common" in result.stderr


def test_demo_help_names_every_env_and_agent():
    text = subprocess.run([str(WS_ROOT / "scripts" / "demo.sh"), "--help"],
                          capture_output=True, text=True, timeout=30).stdout
    env_block = re.search(r"^\s+--env .*?one of:\n(.*?)\n\s+--agent", text, re.S | re.M).group(1)
    agent_block = re.search(r"^\s+--agent .*?one of:\n(.*?)\n\s+--episodes", text,
                            re.S | re.M).group(1)
    assert env_block.split() == list(ENVIRONMENTS)
    assert agent_block.split() == list(AGENTS)


@pytest.mark.parametrize(
    "args,message",
    [(["--episodes", "zero"], "--episodes must be a positive integer"),
     (["--steps", "-3"], "--steps must be a positive integer"),
     (["--seed"], "--seed needs a value")],
)
def test_demo_rejects_bad_arguments(args, message):
    result = subprocess.run([str(WS_ROOT / "scripts" / "demo.sh"), *args],
                            capture_output=True, text=True, timeout=30)
    assert result.returncode == 2 and message in result.stderr


def demo(*args, timeout=120):
    return subprocess.run([str(WS_ROOT / "scripts" / "demo.sh"), *args], capture_output=True,
                          text=True, timeout=timeout, stdin=subprocess.DEVNULL)


def test_demo_fails_at_once_on_a_bad_env():
    # the timeout only guards against the old hang: the agent waited forever
    result = demo("--env", "taxy", timeout=90)
    output = result.stdout + result.stderr
    assert result.returncode == 2, output
    assert "env: error: unknown environment 'taxy'; valid names:" in output
    assert "the env node stopped (exit code 2)" in output
    assert "Traceback" not in output and "agent finished" not in output


def test_demo_fails_at_once_on_bad_agent_options():
    result = demo("--agent", "savedpolicy", timeout=90)
    output = result.stdout + result.stderr
    assert result.returncode == 2, output
    assert "agent: error: agent 'savedpolicy' needs the filename option" in output
    assert "Traceback" not in output


@pytest.mark.parametrize("env", ["lightworld", "car2to5"])
def test_demo_ends_on_a_domain_that_never_ends(env):
    result = demo("--env", env, "--steps", "200")
    assert result.returncode == 0, result.stdout + result.stderr
    assert "stopped after 200 actions (steps)" in result.stdout + result.stderr
    assert "agent finished" in result.stdout


def test_demo_stops_cleanly_on_ctrl_c():
    process = subprocess.Popen([str(WS_ROOT / "scripts" / "demo.sh"), "--env", "taxi",
                                "--agent", "texplore"],
                               stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                               stdin=subprocess.DEVNULL)
    lines = []
    try:
        progress = 0
        for line in process.stdout:  # until the agent acts, numba's compiling done
            lines.append(line)
            progress += bool(re.search(r"episode 1: \d+ actions so far", line))
            if progress == 2:
                break
        process.send_signal(signal.SIGINT)
        rest, _ = process.communicate(timeout=60)
    finally:
        if process.poll() is None:
            process.kill()
    output = "".join(lines) + rest
    assert process.returncode == 130, output
    assert "[demo] interrupted; both nodes stopped" in output
    for sign in ("Traceback", "Failed to publish", "Exception in", "Error occurred"):
        assert sign not in output, output


def test_activation_puts_the_commands_on_path():
    script = (f"source {WS_ROOT}/scripts/activate.sh >/dev/null && command -v env && "
              "rl-env --help | head -n 1 && rl-agent --help | head -n 1 && "
              "experiment --help | head -n 1")
    result = subprocess.run(["bash", "-c", script], capture_output=True, text=True, timeout=120,
                            env={k: v for k, v in os.environ.items() if k != "PYTHONPATH"})
    assert result.returncode == 0, result.stderr
    lines = result.stdout.splitlines()
    assert lines[0] in ("/usr/bin/env", "/bin/env")  # coreutils' env is not shadowed
    assert [line.split()[:2] for line in lines[1:]] == [
        ["usage:", "rl-env"], ["usage:", "rl-agent"], ["usage:", "experiment"]]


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
    assert "could not reach the package index" in result.stderr
    assert "Traceback" not in result.stderr
