"""The wheel carries the model and energy data and finds them when installed (not from a checkout)."""
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def test_wheel_ships_models_and_energy_profiles(tmp_path):
    res = subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "-q",
                          "-w", str(tmp_path / "dist"), str(ROOT)], capture_output=True, text=True)
    assert res.returncode == 0, res.stderr[-2000:]
    (whl,) = (tmp_path / "dist").glob("neuromap-*.whl")
    names = zipfile.ZipFile(whl).namelist()
    shipped_models = {Path(n).name for n in names if n.startswith("neuromap/data/models/")}
    shipped_energy = {Path(n).name for n in names if n.startswith("neuromap/data/energy/")}
    assert {p.name for p in (ROOT / "models").glob("*.toml")} <= shipped_models
    assert {p.name for p in (ROOT / "energy").glob("*.toml")} <= shipped_energy
    site = tmp_path / "site"
    zipfile.ZipFile(whl).extractall(site)
    code = ("import neuromap.data as d, neuromap.config as c, neuromap.energy.profile as e;"
            "assert str(d.data_dir('models')).startswith(%r), d.data_dir('models');"
            "c.load_model('hexapod_gait'); e.load_profile('loihi1'); print('ok')" % str(site))
    run = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True, text=True,
                         env={"PYTHONPATH": str(site), "PATH": "/usr/bin:/bin", "PYTHONNOUSERSITE": "1"})
    assert run.returncode == 0 and run.stdout.strip() == "ok", run.stderr[-2000:]


def _fresh_venv(tmp_path):
    """A new venv of this interpreter's Python with neuromap's wheel installed as a user would
    (``pip install neuromap-*.whl``, dependencies resolved by pip from its configured index and its
    local cache; ``--no-compile`` saves a third of the time)."""
    import os

    dist = tmp_path / "dist"
    res = subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "-q",
                          "-w", str(dist), str(ROOT)], capture_output=True, text=True)
    assert res.returncode == 0, res.stderr[-2000:]
    (whl,) = dist.glob("neuromap-*.whl")
    venv = tmp_path / "venv"
    subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True)
    env = {k: v for k, v in os.environ.items() if not k.startswith(("PYTHON", "VIRTUAL_ENV"))}
    env.update(PATH=f"{venv / 'bin'}:/usr/bin:/bin", PYTHONNOUSERSITE="1", PIP_DISABLE_PIP_VERSION_CHECK="1")
    res = subprocess.run([str(venv / "bin" / "pip"), "install", "-q", "--no-compile", "--prefer-binary", str(whl)],
                         capture_output=True, text=True, env=env)
    assert res.returncode == 0, res.stderr[-3000:]
    return venv, env


@pytest.mark.slow
def test_pip_install_is_a_whole_install(tmp_path):
    """``pip install`` of the wheel into a fresh venv, then ``neuromap demo --quick`` and ``neuromap
    validate`` from a folder outside the checkout: exit 0, no missing module. Cost, measured on the
    2 shared cores of the development machine: the install ~2.5 min and the quick demo 6-8 min at a
    load average of 15-30 (1013 s in all at ~30); expect a fraction of that on an idle machine."""
    venv, env = _fresh_venv(tmp_path)
    away = tmp_path / "elsewhere"
    away.mkdir()
    where = subprocess.run([str(venv / "bin" / "python"), "-c", "import neuromap; print(neuromap.__file__)"],
                           cwd=away, capture_output=True, text=True, env=env)
    assert where.returncode == 0 and where.stdout.startswith(str(venv)), where.stdout + where.stderr
    demo = subprocess.run([str(venv / "bin" / "neuromap"), "demo", "--quick", "--out", "rep", "--work", "work"],
                          cwd=away, capture_output=True, text=True, env=env, timeout=900)
    assert demo.returncode == 0, demo.stderr[-3000:]
    assert "ModuleNotFoundError" not in demo.stderr and "Traceback" not in demo.stderr
    html = (away / "rep" / "report.html").read_text()
    assert "SANA-FE" in html and "tripod_animation" in html
    (rec,) = (away / "work" / "recordings").glob("*/tripod_recut.h5")
    (model,) = (away / "work" / "runs").glob("*/model")
    val = subprocess.run([str(venv / "bin" / "neuromap"), "validate", str(rec), "--model", str(model), "--out", "val"],
                         cwd=away, capture_output=True, text=True, env=env, timeout=600)
    assert val.returncode == 0, val.stderr[-3000:]
    assert "failed" not in val.stderr and "ModuleNotFoundError" not in val.stderr, val.stderr[-3000:]
    assert (away / "val" / "crossval.json").is_file()


def test_lava_missing_says_exactly_what_to_do(monkeypatch):
    """Python 3.11+: lava-nc does not install from its metadata; the Lava backends say how to get it."""
    import neuromap.snn.backend as snn
    from neuromap.errors import UserError

    msg = snn.lava_missing_message("lava-fixed", (3, 12, 1))
    assert "Python 3.12" in msg and "--ignore-requires-python lava-nc==0.10.0" in msg and "Python 3.10" in msg
    assert "pip install lava-nc==0.10.0" in snn.lava_missing_message("lava", (3, 10, 13))
    monkeypatch.setattr(snn, "lava_installed", lambda: False)
    for be in ("lava", "lava-fixed"):
        try:
            snn.get_backend(be)
        except UserError as exc:
            assert "needs lava-nc 0.10.0" in str(exc) and "\n" not in str(exc)
        else:
            raise AssertionError(f"get_backend({be!r}) did not fail without lava")
    assert snn.get_backend("numpy") is not None
