"""Progress display: a tqdm bar on a terminal; on any other stream (CI, a log file) a few plain
lines and no carriage returns. Every command makes its display with outputs.progress_bar."""

import io

import pytest

from nlnrc_style.outputs import progress_bar
from training.cli import main


class _Tty(io.StringIO):
    def isatty(self):
        return True


def test_plain_lines_when_the_stream_is_not_a_terminal():
    s = io.StringIO()
    bar = progress_bar(total=100_000, desc="render x", unit="spl", unit_scale=True, stream=s)
    for _ in range(1000):
        bar.update(100)
    bar.set_postfix(loss="0.1234")
    bar.close()
    bar.close()  # closing twice writes nothing more
    out = s.getvalue()
    lines = out.splitlines()
    assert "\r" not in out and "\x1b" not in out
    assert 2 <= len(lines) <= 12, lines
    assert lines[-1].startswith("render x: 100%") and "100k/100k spl" in lines[-1] and "loss=0.1234" in lines[-1]


def test_plain_lines_count_from_initial_and_say_where_they_stopped():
    s = io.StringIO()
    bar = progress_bar(total=10, desc="train", unit="it", initial=4, stream=s)
    for _ in range(3):
        bar.update(1)
    bar.close()
    lines = s.getvalue().splitlines()
    assert len(lines) <= 4 and lines[-1].startswith("train: 70% (7/10 it") and "stopped" in lines[-1]


def test_a_terminal_gets_a_tqdm_bar():
    from tqdm import tqdm

    bar = progress_bar(total=10, desc="x", stream=_Tty())
    assert isinstance(bar, tqdm)
    bar.close()


@pytest.mark.parametrize("cmd", ["render", "train"])
def test_commands_write_plain_progress_to_a_non_terminal_stderr(cmd, tmp_path, capsys):
    if cmd == "render":
        argv = ["render", "cornell-box", "--spp", "4", "--width", "16", "--height", "16", "--out",
                str(tmp_path / "r.exr")]
    else:
        argv = ["train", "cornell-box", "--set", "training.iterations=3", "--set", "training.paths_per_iter=256",
                "--set", "training.batch_size=256", "--set", "training.batches_per_iter=1", "--width", "8",
                "--height", "8", "--out", str(tmp_path / "run")]
    assert main(argv) == 0
    err = capsys.readouterr().err
    progress = [ln for ln in err.splitlines() if ln.startswith(("render ", "train:"))]
    assert "\r" not in err and 1 <= len(progress) <= 12, err
    assert progress[-1].split(":")[1].strip().startswith("100%")
