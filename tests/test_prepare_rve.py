"""The RVE recipe: seeded, validated, reports its state."""
import json
import subprocess
import sys

import pytest

from conftest import ROOT, prepare


def positions(path):
    code = ("from yade_scripts import dem; dem.O.load(%r); "
            "print(*[float(c).hex() for b in dem.O.bodies for c in (b.state.pos[0], b.state.pos[1], b.shape.radius)])" % path)
    return subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, check=True).stdout.split()


def test_seed_reproduces_and_other_seeds_differ(tmp_path, rve60):
    again = prepare(tmp_path / "again.yade.bin", 60, seed=1)
    other = prepare(tmp_path / "other.yade.bin", 60, seed=2)
    assert positions(again) == positions(rve60)
    assert positions(other) != positions(rve60)
    meta = json.load(open(again + ".json"))
    assert meta["parameters"]["seed"] == 1 and meta["parameters"]["particles"] == 60
    assert 0.12 < meta["void_ratio"] < 0.25
    assert abs(meta["mean_stress"] + 1e5) < 2e2
    assert meta["contacts"] > 60 and 3.5 < meta["coordination"] < 5
    assert meta["yade_version"]


@pytest.mark.parametrize("args, message", [
    (["--radius-min", "0.007", "--radius-max", "0.003"], "rve.radius_min (0.007) must be < rve.radius_max (0.003)"),
    (["--pressure", "-100"], "rve.pressure must be > 0, got -100"),
    (["--particles", "0"], "rve.particles must be an integer >= 2 and <= 100000, got 0"),
    (["--particles", "1"], "rve.particles must be an integer >= 2 and <= 100000, got 1"),
    (["--friction", "2"], "rve.friction must be <= 1.5708, got 2"),
])
def test_bad_parameters_are_named(tmp_path, args, message):
    r = subprocess.run([sys.executable, "-m", "yade_scripts.prepare_rve", "--out", str(tmp_path / "x.yade.bin")] + args,
                       cwd=ROOT, capture_output=True, text=True)
    assert r.returncode == 2
    assert message in r.stderr
    assert not (tmp_path / "x.yade.bin").exists()


def test_config_file_unknown_key(tmp_path):
    cfg = tmp_path / "rve.toml"
    cfg.write_text("[rve]\nparticles = 50\nradius = 3\n")
    r = subprocess.run([sys.executable, "-m", "yade_scripts.prepare_rve", "--config", str(cfg), "--out",
                        str(tmp_path / "x.yade.bin")], cwd=ROOT, capture_output=True, text=True)
    assert r.returncode == 2 and "unknown key rve.radius" in r.stderr
