import numpy as np
import pytest

from genfuzzy.animation import animate_run, read_timeseries


def _csv(path, n=40):
    t = np.arange(n) * 0.05
    with open(path, "w") as fh:
        fh.write("time,reference_output,angle,voltage\n")
        for k in range(n):
            fh.write(f"{t[k]},{np.sin(t[k])},{np.sin(t[k]) + 0.1},{16.5 * np.cos(t[k])}\n")
    return path


def test_gif_has_the_requested_frames(tmp_path):
    from PIL import Image

    info = animate_run(_csv(tmp_path / "run.csv"), tmp_path / "run.gif", max_frames=10, fps=10)
    assert info["frames"] == 10 and info["samples_per_frame"] == 4
    with Image.open(tmp_path / "run.gif") as im:
        assert im.n_frames == 10


def test_bad_inputs(tmp_path):
    bad = tmp_path / "bad.csv"
    bad.write_text("a,b\n1,2\n3,4\n")
    with pytest.raises(ValueError, match="no column"):
        read_timeseries(bad)
    with pytest.raises(ValueError, match=r"\.gif or \.mp4"):
        animate_run(_csv(tmp_path / "run.csv"), tmp_path / "run.avi")
    with pytest.raises(ValueError, match="max_frames"):
        animate_run(_csv(tmp_path / "run.csv"), tmp_path / "run.gif", max_frames=1)
