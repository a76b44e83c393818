"""The posture-gym command: outputs written, bad input a one-line error."""

import numpy as np
from PIL import Image

from posture_gym.cli import main


def test_demo_writes_picture_and_animations(tmp_path, capsys):
    assert main(["demo", "--out", str(tmp_path), "--seconds", "0.3", "--fps", "10"]) == 0
    with Image.open(tmp_path / "demo.png") as im:
        png = np.asarray(im.convert("RGB"))
    assert png.shape[0] > 100 and png.shape[1] > 500 and png.min() < 100
    for mode in ("zero", "gravity"):
        with Image.open(tmp_path / f"demo_{mode}_torque.gif") as gif:
            assert gif.n_frames >= 5
    assert "wrote" in capsys.readouterr().out


def test_a_push_that_topples_the_robot_ends_the_animation_at_the_fall(tmp_path, capsys):
    # limp for a minute, the robot is down after 0.82 s: 21 frames at 25 fps, not 1501
    assert main(["demo", "--out", str(tmp_path), "--duration", "60", "--dt", "1e-3"]) == 0
    printed = capsys.readouterr().out
    assert printed.count("fell during the push, 0.8") == 2, printed
    for mode in ("zero", "gravity"):
        with Image.open(tmp_path / f"demo_{mode}_torque.gif") as gif:
            assert gif.n_frames < 30
    assert main(["demo", "--out", str(tmp_path), "--force", "5", "--duration", "0.2"]) == 0
    assert "stood through 2.00 s of gravity-compensating torque" in capsys.readouterr().out


def test_output_path_that_is_a_file_is_a_one_line_error(tmp_path, capsys):
    f = tmp_path / "file"
    f.write_text("x")
    assert main(["demo", "--out", str(f)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "is a file" in err


def test_frame_rates_a_gif_cannot_hold_are_refused_naming_the_flag(tmp_path, capsys):
    import pytest

    for fps, message in (("1e-9", "--fps must be at least 0.5"), ("1000", "--fps must be at most 100")):
        with pytest.raises(SystemExit) as exit_info:
            main(["demo", "--out", str(tmp_path), "--fps", fps])
        assert exit_info.value.code == 2 and message in capsys.readouterr().err


def test_version_and_help_read_as_text(capsys):
    import pytest

    from posture_gym import __version__

    with pytest.raises(SystemExit):
        main(["--version"])
    assert capsys.readouterr().out.strip() == f"posture-gym {__version__}"
    with pytest.raises(SystemExit):
        main(["--help"])
    out = capsys.readouterr().out
    assert "reproduce" in out and "``" not in out and ":mod:" not in out
