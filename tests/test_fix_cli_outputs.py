"""--out of imitate and train: never a model directory, never merged into (defect 1); a missing
folder is said to be missing and no folder is made by a failed command (defect 3b). The commands
run through ``neuromap.cli.main`` in this process (``nm_cli.run_main``: exit code and stderr as the
real command gives them; a subprocess each cost an interpreter start and neuromap's imports)."""
import shutil
import threading

import pytest
from nm_cli import run_main

from neuromap.atomic import OutLock, OutputDir
from neuromap.errors import UserError


def _cli(*args, cwd=None):
    res = run_main(*args, cwd=cwd)
    return res.returncode, res.stderr.strip().splitlines()


def _files(d):
    return {p.relative_to(d).as_posix(): p.read_bytes() for p in sorted(d.rglob("*")) if p.is_file()}


def _refused(rc, err, *fragments):
    assert rc == 2 and len(err) == 1 and err[0].startswith("error: "), err
    for f in fragments:
        assert f in err[0], err


@pytest.fixture(scope="module")
def run_dir(tripod_run):
    """A previous run directory: the session's imitate run of the re-cut tripod (conftest.py)."""
    return tripod_run


def test_imitate_refuses_a_model_directory_as_out(demo_recordings, trained_model, tmp_path):
    model = tmp_path / "model"
    shutil.copytree(trained_model, model)
    other = tmp_path / "other_model"
    shutil.copytree(trained_model, other)
    before = _files(model), _files(other)
    rec = demo_recordings["tripod"]
    _refused(*_cli("imitate", rec, "--model", model, "--out", model), "is the model directory the run uses")
    _refused(*_cli("imitate", rec, "--model", model, "--out", model / "run"), "inside the model directory")
    _refused(*_cli("imitate", rec, "--model", model, "--out", other), "is a model directory")
    _refused(*_cli("imitate", rec, "--model", model, "--out", other / "a" / "run"), "inside the model directory")
    assert (_files(model), _files(other)) == before           # not a byte changed, nothing added
    assert sorted(p.name for p in tmp_path.iterdir()) == ["model", "other_model"]   # no lock, no staging


def test_imitate_out_holding_other_files_is_refused_a_previous_run_is_replaced_whole(
        demo_recordings, trained_model, run_dir, tmp_path):
    out = tmp_path / "run"
    shutil.copytree(run_dir, out)
    good = _files(out)
    (out / "myfile").write_text("mine\n")
    rc, err = _cli("imitate", demo_recordings["tripod"], "--model", trained_model, "--out", out)
    _refused(rc, err, "--out", "myfile", "not a previous run directory")
    assert (out / "myfile").read_text() == "mine\n" and _files(out) == dict(good, myfile=b"mine\n")
    (out / "myfile").unlink()
    (out / "network_activity.npz").write_bytes(b"stale")   # a run-directory file the new run does not write
    rc, err = _cli("imitate", demo_recordings["tripod"], "--model", trained_model, "--out", out)
    assert rc == 0, err
    assert _files(out).keys() == good.keys()                  # replaced whole: the stale file is gone
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run"]


def test_outputdir_replace_whole_and_its_check(tmp_path):
    final = tmp_path / "d"
    final.mkdir()
    (final / "old.txt").write_text("old")
    with OutputDir(final, replace=lambda f: None) as od:
        od.write_text("new.txt", "new")
        other = []
        t = threading.Thread(target=lambda: other.append(pytest.raises(UserError, OutputDir, final)))
        t.start()
        t.join()                                              # the lock still holds: one writer at a time
        assert other and "another neuromap run" in str(other[0].value)
    assert sorted(p.name for p in final.iterdir()) == ["new.txt", "provenance.json"]

    def refuse(f):
        raise UserError(f"--out {f} is not mine")

    with pytest.raises(UserError, match="is not mine"):
        with OutputDir(final, replace=refuse) as od:
            od.write_text("newer.txt", "x")
    assert sorted(p.name for p in final.iterdir()) == ["new.txt", "provenance.json"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["d"]   # no staging folder, no lock file left


def test_train_refuses_a_folder_of_other_files(demo_recordings, tmp_path):
    out = tmp_path / "data"
    out.mkdir()
    (out / "notes.txt").write_text("keep\n")
    _refused(*_cli("train", demo_recordings["train"], "--out", out, "--roi", "auto", "--quiet"),
             "notes.txt", "not a previous model directory")
    assert sorted(p.name for p in out.iterdir()) == ["notes.txt"]


def test_what_each_kind_may_replace(trained_model, run_dir, tmp_path):
    from neuromap.rundir import check_model_out, check_run_out

    check_model_out(trained_model)            # a previous model directory: replaced whole by train
    check_run_out(run_dir)                    # a previous run directory: replaced whole by imitate
    check_run_out(tmp_path / "new")
    (tmp_path / "empty").mkdir()
    check_run_out(tmp_path / "empty")
    check_model_out(tmp_path / "empty")
    with pytest.raises(UserError, match="is a model directory"):
        check_run_out(trained_model)
    with pytest.raises(UserError, match="not a previous model directory"):
        check_model_out(run_dir)
    with pytest.raises(UserError, match="inside the model directory"):
        check_model_out(trained_model / "again")


def test_a_missing_folder_is_named_missing_and_no_folder_is_made(demo_recordings, trained_model, tmp_path):
    _refused(*_cli("energy", "nonexist", "--profile", "loihi1", "--out", "nonexist/e", cwd=tmp_path),
             "nonexist: run directory not found")
    _refused(*_cli("imitate", demo_recordings["tripod"], "--model", "nonexist", "--out", "a/b/run", cwd=tmp_path),
             "nonexist: model directory not found")
    _refused(*_cli("animate", "nonexist", "--out", "x/a.gif", cwd=tmp_path), "run directory not found")
    assert list(tmp_path.iterdir()) == []     # neither the folders above --out nor a lock file


def test_the_lock_of_an_out_whose_folder_is_missing_excludes_and_makes_nothing(tmp_path):
    final = tmp_path / "a" / "b" / "c"
    from test_concurrency import lock_errors_from_another_thread

    lock = OutLock(final).acquire()
    errors = lock_errors_from_another_thread(final)
    assert errors and "another neuromap run" in errors[0]
    assert not (tmp_path / "a").exists()
    lock.release()
    assert list(tmp_path.iterdir()) == []
    with OutputDir(final) as od:               # the missing folders are made at the commit
        od.write_text("x.txt", "1")
    assert (final / "x.txt").read_text() == "1" and sorted(p.name for p in tmp_path.iterdir()) == ["a"]


def test_files_written_into_a_model_keep_its_provenance(trained_model, tmp_path):
    """`energy MODEL --out MODEL` (or validate, report, import into a folder) adds its files to the
    model directory: the model's provenance.json (what trained it) stays, and the command is added
    to its "updates" with the files it wrote (once, last, when it is run again)."""
    import json

    model = tmp_path / "m"
    shutil.copytree(trained_model, model)
    before = json.loads((model / "provenance.json").read_text())
    assert before["command"][1] == "train" and "updates" not in before
    from neuromap.cli import main

    for profile in ("loihi1", "spinnaker2", "loihi1"):
        assert main(["energy", str(model), "--out", str(model), "--profile", profile]) == 0
    after = json.loads((model / "provenance.json").read_text())
    assert {k: v for k, v in after.items() if k != "updates"} == before
    assert [u["command"][-1] for u in after["updates"]] == ["spinnaker2", "loihi1"]
    assert after["updates"][-1]["files"] == ["energy.csv", "energy.json", "energy.md", "energy_frames.csv"]
    assert after["updates"][-1]["packages"] == before["packages"]


def test_outputdir_merge_keeps_the_folder_provenance(tmp_path):
    """The merge itself: the folder's own command writing again adds nothing; a provenance.json that
    is not a JSON object is replaced."""
    import json

    from neuromap.atomic import COMMAND

    final = tmp_path / "d"
    for cmd, name in ((["neuromap", "demo"], "a.txt"), (["neuromap", "demo"], "b.txt"), (["neuromap", "report"], "c.txt")):
        token = COMMAND.set(cmd)
        try:
            with OutputDir(final) as od:
                od.write_text(name, "x")
        finally:
            COMMAND.reset(token)
    prov = json.loads((final / "provenance.json").read_text())
    assert prov["command"] == ["neuromap", "demo"]
    assert [(u["command"], u["files"]) for u in prov["updates"]] == [(["neuromap", "report"], ["c.txt"])]
    (final / "provenance.json").write_text("[1, 2]")
    with OutputDir(final) as od:
        od.write_text("d.txt", "x")
    assert isinstance(json.loads((final / "provenance.json").read_text()), dict)
