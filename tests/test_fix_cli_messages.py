"""One-line refusals that say what the user gave: a CSV value quoted as the file holds it (defect 2),
animate naming only the options given (defect 3a), no sensor warning before a refusal (defect 4).

The commands run in this process (``neuromap.cli.main``, which ``python -m neuromap`` exits with):
a new process per command costs about a second each (numba's import and its cache)."""
import pytest

from neuromap.cli import main
from neuromap.errors import UserError


@pytest.fixture
def _cli(capsys):
    """``neuromap ARGS`` in this process: (exit code, stderr lines)."""
    def cli(*args):
        capsys.readouterr()
        rc = main([str(a) for a in args])
        return rc, capsys.readouterr().err.strip().splitlines()
    return cli


def _one_error(rc, err):
    assert rc == 2 and len(err) == 1 and err[0].startswith("error: "), err
    return err[0]


@pytest.mark.parametrize("value", ["99999999999999999999", "-99999999999999999999", "18446744073709551615",
                                   "1e30"])
def test_csv_value_out_of_range_is_quoted_as_the_file_holds_it(tmp_path, value, _cli):
    p = tmp_path / "huge.csv"
    p.write_text(f"t,x,y,p\n0,1,2,1\n{value},7,4,0\n")
    msg = _one_error(*_cli("info", p, "--check"))
    assert f"value {value} out of range in column t at data row 2" in msg, msg


def test_csv_value_in_a_later_chunk_is_quoted_from_its_row(tmp_path):
    from neuromap.events.io._csv_pandas import pandas_chunks

    p = tmp_path / "late.csv"
    rows = [f"{i},1,2,1" for i in range(7)] + ["7,123456789012345678901234,2,1"]
    p.write_text("t,x,y,p\n# a comment line\n" + "\n".join(rows) + "\n")
    with pytest.raises(UserError, match=r"value 123456789012345678901234 out of range in column x at data row 8"):
        for _ in pandas_chunks(p, 3):
            pass


def test_a_refused_csv_gets_its_error_and_no_sensor_warning_a_good_one_its_warning(tmp_path, _cli):
    for name, body, why in (("p2", "0,1,2,2\n10,3,4,0\n", "polarity"),
                            ("unsorted", "10,1,2,1\n5,3,4,0\n", "timestamps decrease")):
        p = tmp_path / f"{name}.csv"
        p.write_text("t,x,y,p\n" + body)
        msg = _one_error(*_cli("info", p, "--check"))   # the error only: no warning line before it
        assert why in msg and "taking" not in msg, msg
    p = tmp_path / "ok.csv"
    p.write_text("t,x,y,p\n0,1,2,1\n10,3,4,0\n")   # read without a problem: the warning, once
    rc, err = _cli("info", p, "--check")
    assert rc == 0 and len(err) == 1 and err[0].startswith("warning: ") and "taking 240x180" in err[0], err


def test_animate_names_only_the_options_given(tripod_run, tmp_path, _cli):
    run = tripod_run
    gif = tmp_path / "a.gif"
    msg = _one_error(*_cli("animate", run, "--out", gif, "--start", "999"))
    assert "--start 999 s" in msg and "lie outside the run" in msg and "--duration" not in msg and "None" not in msg
    msg = _one_error(*_cli("animate", run, "--out", gif, "--duration", "0.001"))
    assert "--duration 0.001 s" in msg and "--start" not in msg and "None" not in msg
    for bad in (("--start", "nan"), ("--duration", "inf"), ("--fps", "nan")):
        msg = _one_error(*_cli("animate", run, "--out", gif, *bad))
        assert bad[0] in msg
    assert not gif.exists()
