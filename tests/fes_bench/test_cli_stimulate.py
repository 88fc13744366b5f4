"""``fes-bench stimulate``: a thin CLI wrapper of ``muscles.stimulation.simulate_train``."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from fes_bench.cli import build_parser, main
from muscles.stimulation import simulate_train


def read_csv(path: Path) -> dict[str, np.ndarray]:
    """Columns of a CSV written by the command (np.loadtxt parses floats exactly)."""
    header = path.read_text().split("\n", 1)[0].split(",")
    values = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    return {name: values[:, i] for i, name in enumerate(header)}


# model, CLI modulation option, library keyword, value in the library's unit
CASES = [
    ("ding2003", [], {}),
    ("ding2007", ["--pulse-width-us", "300"], {"pulse_width": 300e-6}),
    ("hmed2018", ["--intensity-ma", "50"], {"current": 50.0}),
    ("veltink1992", ["--intensity-ma", "45"], {"current": 45.0}),
]


@pytest.mark.parametrize("model, option, kwargs", CASES, ids=[c[0] for c in CASES])
def test_each_model_writes_the_library_result_on_a_1khz_grid(tmp_path, capsys, model, option, kwargs):
    out = tmp_path / "sub" / f"{model}.csv"  # the folder is created
    code = main(["stimulate", "--model", model, "--frequency-hz", "40", "--duration", "0.5", *option,
                 "--out", str(out)])
    captured = capsys.readouterr()
    assert code == 0, captured.err
    got = read_csv(out)
    ref = simulate_train(model, frequency_hz=40.0, duration=0.5, **kwargs)
    assert list(got) == list(ref)  # time, force, then the model's states as the library names them
    assert list(got)[:2] == ["time", "force"]
    t = got["time"]
    assert t[0] == 0.0 and t[-1] == 0.5 and t.size == 501
    assert np.allclose(np.diff(t), 1e-3, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(t, np.arange(501) / 1000.0)
    f = got["force"]
    assert np.all(np.isfinite(f)) and np.all(f >= 0)
    assert f.max() > 0  # the train recruits something
    for name in ref:  # a thin wrapper: the very same numbers, every column
        np.testing.assert_array_equal(got[name], ref[name], err_msg=name)
    # the one-line summary: peak, final force, pulses, wall time
    line = captured.out.strip()
    assert "\n" not in line
    assert f"peak force {ref['force'].max():.4g} N" in line
    assert f"final force {ref['force'][-1]:.4g} N" in line
    assert "20 pulses" in line and "s wall" in line
    assert not out.with_suffix(".png").exists()


def test_default_modulation_is_the_library_default(tmp_path, capsys):
    """Without --pulse-width-us a ding2007 train gets the model's maximum (600 us), as simulate_train does."""
    out = tmp_path / "d.csv"
    assert main(["stimulate", "--model", "ding2007", "--frequency-hz", "30", "--duration", "0.2",
                 "--out", str(out)]) == 0
    assert "600 us" in capsys.readouterr().out
    np.testing.assert_array_equal(read_csv(out)["force"],
                                  simulate_train("ding2007", frequency_hz=30, duration=0.2)["force"])


def test_fatigue_reduces_capacity_over_a_long_train(tmp_path, capsys):
    """ding2007 at 40 Hz, 600 us, 120 s: the capacity a_scale falls and the force with it.

    Over the first ~15 s of a Ding-fatigue train the force *rises* (tau1 grows and twitches
    fuse more: last-second peak 250 N > first-second 218 N at 30 s), so a 30 s train would not
    show the decline; at 120 s the last-second peak is ~86 N.
    """
    fat, rest = tmp_path / "fat.csv", tmp_path / "rest.csv"
    base = ["stimulate", "--model", "ding2007", "--frequency-hz", "40", "--duration", "120"]
    assert main([*base, "--fatigue", "--out", str(fat)]) == 0
    assert main([*base, "--out", str(rest)]) == 0
    capsys.readouterr()
    f, r = read_csv(fat), read_csv(rest)
    first, last = f["force"][:1000].max(), f["force"][-1000:].max()
    assert last < 0.5 * first
    assert np.all(np.diff(f["a"]) <= 0) and f["a"][-1] < 0.2 * f["a"][0]  # capacity only falls
    assert np.all(r["a"] == r["a"][0])  # without --fatigue the fatigue states stay rested
    assert f["force"][-1000:].max() < r["force"][-1000:].max()
    np.testing.assert_array_equal(f["force"], simulate_train("ding2007", frequency_hz=40, duration=120,
                                                             fatigue=True)["force"])


def test_plot_writes_a_png_next_to_the_csv(tmp_path, capsys):
    out = tmp_path / "run.csv"
    assert main(["stimulate", "--model", "hmed2018", "--frequency-hz", "50", "--duration", "0.5",
                 "--intensity-ma", "80", "--fatigue", "--out", str(out), "--plot"]) == 0
    png = tmp_path / "run.png"
    assert png.stat().st_size > 1000
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert str(png) in capsys.readouterr().out


def _unwritable(tmp_path: Path) -> str:
    blocker = tmp_path / "blocker"
    blocker.write_text("a file where the folder should be")  # works as root too, unlike chmod
    return str(blocker / "out.csv")


BAD = [
    ("unknown model", ["--model", "ding2099"], "--model", "ding2003, ding2007, hmed2018, veltink1992"),
    ("both modulations", ["--model", "ding2007", "--pulse-width-us", "300", "--intensity-ma", "50"],
     "--pulse-width-us and --intensity-ma", "mutually exclusive"),
    ("intensity for ding2007", ["--model", "ding2007", "--intensity-ma", "50"], "--intensity-ma", "--pulse-width-us"),
    ("width for hmed2018", ["--model", "hmed2018", "--pulse-width-us", "300"], "--pulse-width-us", "--intensity-ma"),
    ("width for veltink1992", ["--model", "veltink1992", "--pulse-width-us", "300"], "--pulse-width-us",
     "--intensity-ma"),
    ("any modulation for ding2003", ["--model", "ding2003", "--intensity-ma", "50"], "--intensity-ma",
     "pulse times only"),
    ("zero frequency", ["--model", "ding2003", "--frequency-hz", "0"], "--frequency-hz", "(0, 1000] Hz"),
    ("frequency not a number", ["--model", "ding2003", "--frequency-hz", "forty"], "--frequency-hz", "Hz"),
    ("negative duration", ["--model", "ding2003", "--duration", "-1"], "--duration", "(0, 3600] s"),
    ("absurd duration", ["--model", "ding2003", "--duration", "1e5"], "--duration", "(0, 3600] s"),
    ("infinite duration", ["--model", "ding2003", "--duration", "inf"], "--duration", "(0, 3600] s"),
    ("pulse width too long", ["--model", "ding2007", "--pulse-width-us", "5000"], "--pulse-width-us", "us"),
    ("negative current", ["--model", "veltink1992", "--intensity-ma", "-5"], "--intensity-ma", "[0, 200] mA"),
    ("unwritable out", ["--model", "ding2003", "--out", None], "--out", "not a folder"),
    ("out not a csv", ["--model", "ding2003", "--out", "x.txt"], "--out", ".csv"),
]


@pytest.mark.parametrize("what, args, option, allowed", BAD, ids=[b[0] for b in BAD])
def test_bad_input_exits_2_naming_the_option(tmp_path, capsys, what, args, option, allowed):
    opts = {"--frequency-hz": "40", "--duration": "0.5", "--out": str(tmp_path / "o" / "out.csv")}
    it = iter(args)
    given = dict(zip(it, it))
    if "--out" in given:
        given["--out"] = _unwritable(tmp_path) if given["--out"] is None else str(tmp_path / given["--out"])
    opts.update(given)
    before = sorted(p.name for p in tmp_path.rglob("*"))
    code = main(["stimulate", *[x for kv in opts.items() for x in kv], "--plot"])
    err = capsys.readouterr().err
    assert code == 2
    assert err.startswith("fes-bench stimulate: ") and err.count("\n") == 1  # one line
    assert option in err and allowed in err
    assert "Traceback" not in err
    assert sorted(p.name for p in tmp_path.rglob("*")) == before  # nothing written, no folder created


def test_existing_csv_refused_unless_overwrite(tmp_path, capsys):
    out = tmp_path / "r.csv"
    out.write_text("keep me")
    args = ["stimulate", "--model", "ding2003", "--frequency-hz", "20", "--duration", "0.1", "--out", str(out)]
    assert main(args) == 2
    err = capsys.readouterr().err
    assert "--overwrite" in err and "Traceback" not in err
    assert out.read_text() == "keep me"
    assert main([*args, "--overwrite"]) == 0
    assert read_csv(out)["time"].size == 101


def test_existing_png_refused_with_plot_unless_overwrite(tmp_path, capsys):
    (tmp_path / "r.png").write_bytes(b"old")
    args = ["stimulate", "--model", "ding2003", "--frequency-hz", "20", "--duration", "0.1",
            "--out", str(tmp_path / "r.csv"), "--plot"]
    assert main(args) == 2
    assert "r.png exists" in capsys.readouterr().err
    assert not (tmp_path / "r.csv").exists()
    assert main([*args, "--overwrite"]) == 0
    assert (tmp_path / "r.png").read_bytes()[:4] == b"\x89PNG"


def test_help_documents_units(capsys):
    parser = build_parser()
    with pytest.raises(SystemExit) as exc:
        parser.parse_args(["stimulate", "--help"])
    assert exc.value.code == 0
    text = " ".join(capsys.readouterr().out.split())
    assert "usage: fes-bench stimulate --model M --frequency-hz F --duration T " \
           "[--pulse-width-us W | --intensity-ma I] [--fatigue] --out F.csv" in text
    for unit in ("pulse frequency (Hz)", "length (s)", "(microseconds", "(mA)", "1 kHz", "force (N)"):
        assert unit in text, unit
