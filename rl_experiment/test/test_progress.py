import io
import re

from rl_experiment.progress import Progress


class Terminal(io.StringIO):
    def isatty(self):
        return True


def test_bar_is_drawn_on_a_terminal_and_cleared_for_output_lines(capsys):
    screen = Terminal()
    with Progress(4, screen) as progress:
        progress.advance()
        assert screen.getvalue().startswith("\r[#######") and "1/4 episodes" in screen.getvalue()
        assert re.search(r"1/4 episodes, \d+ s elapsed(, \d+ s left)?\x1b\[K$", screen.getvalue())
        progress.echo("-12")
        assert screen.getvalue().endswith("\r\x1b[K")
        progress.advance(3)
        assert "4/4 episodes" in screen.getvalue()
    assert screen.getvalue().endswith("\r\x1b[K") and capsys.readouterr().out == "-12\n"


def test_nothing_is_drawn_elsewhere(capsys):
    stream = io.StringIO()
    with Progress(2, stream) as progress:
        progress.advance(2)
        progress.echo("5")
    assert stream.getvalue() == "" and progress.done == 2 and capsys.readouterr().out == "5\n"
