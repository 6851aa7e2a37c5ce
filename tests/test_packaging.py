"""The wheel carries the model and energy data and finds them when installed (not from a checkout)."""
import subprocess
import sys
import zipfile
from pathlib import Path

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
