"""fogpr_jax/sim/render.py: the output's suffix picks the format; bad requests fail before any work.

Drawing needs OpenGL (EGL), which must be chosen before mujoco is imported: the pictures
themselves are tested through the ``fogpr render`` command in a subprocess (tests/test_cli.py).
"""

import imageio.v3 as iio
import numpy as np
import pytest

from fogpr_jax.sim import render


def _frames(n, h=12, w=16):
    return [np.full((h, w, 3), 20 * k, np.uint8) for k in range(n)]


def test_png_is_the_last_frame_and_gif_holds_every_frame(tmp_path):
    frames = _frames(4)
    png = render.write_frames(tmp_path / "a" / "x.png", frames, fps=10)
    np.testing.assert_array_equal(iio.imread(png), frames[-1])
    gif = iio.imread(render.write_frames(tmp_path / "x.gif", frames, fps=10), index=None)
    assert gif.shape[0] == 4
    np.testing.assert_array_equal(gif[:, 0, 0, 0], [0, 20, 40, 60])


def test_mp4_holds_every_frame_at_the_given_rate(tmp_path):
    pytest.importorskip("imageio_ffmpeg")
    out = render.write_frames(tmp_path / "x.mp4", _frames(5, 32, 32), fps=5)
    assert iio.imread(out, index=None).shape[:3] == (5, 32, 32)


def test_other_suffixes_and_bad_requests_are_refused_naming_the_choices(tmp_path):
    with pytest.raises(ValueError, match=r"use one of \.png, \.gif, \.mp4"):
        render.write_frames(tmp_path / "x.jpg", _frames(1), fps=1)
    with pytest.raises(ValueError, match="no frames"):
        render.write_frames(tmp_path / "x.png", [], fps=1)
    with pytest.raises(ValueError, match="unknown scene 'moon'"):
        render.render("moon", tmp_path / "x.png")
    with pytest.raises(ValueError, match=r"use one of \.png"):
        render.render("rolled_towel", tmp_path / "x.bmp")
    with pytest.raises(ValueError, match="at least 16x16"):
        render.render("rolled_towel", tmp_path / "x.png", width=8, height=8)
    assert not list(tmp_path.iterdir())


def test_the_default_output_is_under_results_renders():
    assert render.default_output("towel_folding").as_posix() == "results/renders/towel_folding.png"
    assert render.default_output("rolled_towel", ".gif").name == "rolled_towel.gif"
