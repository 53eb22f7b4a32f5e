"""thor-drake joint ...: figures as JSON, clear errors for bad input."""

import json

import pytest

from thor_drake import cli


def test_stability_json(capsys):
    assert cli.main(["joint", "stability", "--no-confirm", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["spectral_radius_at_sec_2_5_gains"] < 1.0
    assert out["hip_roll_max_stable_stiffness_nm_rad"] > 400.0


@pytest.mark.parametrize("argv, message", [
    (["joint", "chirp", "--duration", "0"], "--duration must be positive"),
    (["joint", "chirp", "--mass-error", "2"], "--mass-error"),
    (["joint", "impedance-id", "--roll-stiffness", "-1"],
     "--roll-stiffness must be positive"),
    (["joint", "stability", "--damping", "nan"], "--damping"),
])
def test_bad_input(argv, message, capsys):
    assert cli.main(argv) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err


@pytest.mark.parametrize("option", ["--plot", "--plot-velocity"])
def test_unwritable_plot(option, tmp_path, capsys):
    code = cli.main(["joint", "chirp", option,
                     str(tmp_path / "no" / "x.png")])
    assert code == 2 and "does not exist" in capsys.readouterr().err


@pytest.mark.slow
def test_chirp_json_and_velocity_plot(tmp_path, capsys):
    """The chirp's JSON carries the Fig. 2.14 decomposition, and
    --plot-velocity writes the figure."""
    png = tmp_path / "v.png"
    assert cli.main(["joint", "chirp", "--duration", "1.5",
                     "--plot-velocity", str(png)]) == 0
    out = json.loads(capsys.readouterr().out)
    v = out["roll"]["velocity_estimates"]
    for key in ("error_rms", "lag_rms", "noise_rms", "noise_rms_predicted"):
        assert set(v[key]) == {"sea", "encoder"}
    assert v["ratio_bound_vs_true"] >= v["ratio_vs_true"]
    assert png.stat().st_size > 10000
