import io
import re
import subprocess
import sys

import pytest

from rl_agent import warmup


def test_a_stage_prints_one_timed_line():
    out = io.StringIO()
    total = warmup.warm_up(["modelfree"], out=out)  # the fastest stage: no trees, no search
    lines = out.getvalue().splitlines()
    assert re.fullmatch(r"\[warm-up\] compiling Q-learning, Sarsa and Dyna \.\.\. \d+\.\d s",
                        lines[0]), lines
    assert lines[1] == f"[warm-up] done in {total:.1f} s"
    assert len(lines) == 2


def test_unknown_stage_lists_the_valid_ones():
    with pytest.raises(ValueError, match="unknown stage 'trees'; valid stages: c45, m5, "):
        warmup.warm_up(["trees"])


def test_a_failing_stage_exits_1_with_its_error(monkeypatch, capsys):
    def broken():
        raise RuntimeError("no compiler")

    monkeypatch.setattr(warmup, "STAGES", (("broken", "a broken stage", broken),))
    assert warmup.main([]) == 1
    err = capsys.readouterr().err
    assert "[warm-up] compiling a broken stage ... failed after" in err
    assert "[warm-up] error: RuntimeError: no compiler" in err


def test_command_line_help_and_bad_arguments():
    run = [sys.executable, "-m", "rl_agent.warmup"]
    shown = subprocess.run([*run, "--help"], capture_output=True, text=True, timeout=120)
    assert shown.returncode == 0, shown.stderr
    assert shown.stdout.startswith("usage: python -m rl_agent.warmup")
    assert "Exit codes: 0 done, 1 a stage failed, 2 bad arguments." in shown.stdout
    listed = subprocess.run([*run, "--list"], capture_output=True, text=True, timeout=120)
    assert [line.split()[0] for line in listed.stdout.splitlines()] == [
        name for name, _, _ in warmup.STAGES]
    bad = subprocess.run([*run, "--stage", "nope"], capture_output=True, text=True, timeout=120)
    assert bad.returncode == 2 and "invalid choice: 'nope'" in bad.stderr
