"""``spinrig replay --plot``: a recording's theta_nut with its fit, as PNG, SVG or PDF (issue 25)."""

from __future__ import annotations

from pathlib import Path

import pytest

from rig_analysis.cli.main import main

CAMERA = Path(__file__).resolve().parents[1] / "recordings" / "foreign" / "camera.csv"


@pytest.mark.parametrize("suffix, magic", [(".png", b"\x89PNG"), (".svg", b"<?xml"), (".pdf", b"%PDF")])
def test_replay_draws_the_fit_in_the_type_of_the_suffix(tmp_path, capsys, suffix, magic):
    out = tmp_path / f"theta{suffix}"
    assert main(["replay", str(CAMERA), "--plot", str(out)]) == 0
    assert out.read_bytes().startswith(magic)
    if suffix == ".svg":  # the fit's numbers are on the figure (as text, editable in a report)
        text = out.read_text()
        assert "T_nut = 308.8 s" in text and "95 % interval of T_nut: 305.7 .. 312.0 s" in text and "°" in text
    assert f"plot               {out}" in capsys.readouterr().out
    assert not list(tmp_path.glob("*.partial*"))


def test_an_unknown_suffix_is_refused_before_the_analysis(tmp_path, capsys):
    assert main(["replay", str(CAMERA), "--plot", str(tmp_path / "theta.jpg")]) == 2
    assert "the suffix gives the file type, one of .png, .svg, .pdf" in capsys.readouterr().err
    assert not list(tmp_path.iterdir())
