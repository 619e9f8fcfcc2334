"""scripts/make_animation.py: the GIF of a v1 episode and the headline plot of docs/."""

from __future__ import annotations

import json

import pytest
from PIL import Image
from script_modules import load_script


def test_writes_an_animation_and_a_plot_and_refuses_to_replace_them(tmp_path, capsys):
    script = load_script("make_animation")
    gif, png = tmp_path / "v1.gif", tmp_path / "headline.png"
    argv = ["--out", str(gif), "--headline-out", str(png), "--missions", "4", "--first", "0"]
    assert script.main(argv) == 0
    with Image.open(gif) as im:
        assert im.format == "GIF" and im.n_frames == 5  # after reset and each of 4 missions
    with Image.open(png) as im:
        assert im.format == "PNG"
    before = gif.read_bytes(), png.read_bytes()
    capsys.readouterr()
    for what in ("animation", "headline"):
        with pytest.raises(SystemExit):
            script.main([*argv, "--what", what])
        assert "exists; pass --overwrite" in capsys.readouterr().err
    assert (gif.read_bytes(), png.read_bytes()) == before
    assert script.main([*argv, "--what", "animation", "--every", "2", "--overwrite"]) == 0
    with Image.open(gif) as im:
        assert im.n_frames == 3


def test_a_results_file_without_the_headline_is_named(tmp_path, capsys):
    script = load_script("make_animation")
    bad = tmp_path / "baselines.json"
    bad.write_text(json.dumps({"results": []}))
    out = tmp_path / "h.png"
    with pytest.raises(SystemExit):
        script.main(["--what", "headline", "--results", str(bad), "--headline-out", str(out)])
    assert str(bad) in capsys.readouterr().err and not out.exists()
