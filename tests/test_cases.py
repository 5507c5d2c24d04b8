"""Case files: validation names the key, overrides, the TOML writer, the CLI's case-error exit."""
import dataclasses
import os
import tomllib

import pytest

from multiscale import cases, problems
from multiscale.__main__ import main
from multiscale.cases import CaseError

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
CASES = os.path.join(ROOT, "cases")


def write(tmp_path, text):
    p = tmp_path / "case.toml"
    p.write_text(text)
    return str(p)


@pytest.mark.parametrize("name", ["biaxial_smooth", "biaxial_rough", "demo", "tiny_elastic"])
def test_shipped_cases_load(name):
    case = cases.load(os.path.join(CASES, f"{name}.toml"))
    assert os.path.isabs(case.material.packing)


def test_paper_cases():
    smooth = cases.load(os.path.join(CASES, "biaxial_smooth.toml"))
    rough = cases.load(os.path.join(CASES, "biaxial_rough.toml"))
    assert (smooth.problem.nx, smooth.problem.ny) == (8, 16)
    assert smooth.loading.target / smooth.loading.increment == pytest.approx(100)
    assert smooth.material.packing.endswith(os.path.join("rve", "rve_400.yade.bin"))
    assert (smooth.problem.platens, rough.problem.platens) == ("smooth", "rough")
    assert cases.differences(smooth, rough) == ["problem.platens"]


PROBLEM = '[problem]\ntype = "biaxial"\n'
MATERIAL = '[material]\ntype = "linear_elastic"\n'
BASE = PROBLEM + MATERIAL  # the least a case names


@pytest.mark.parametrize("text, message", [
    (BASE + "[newton]\nmax_iterations = 0\n", "newton.max_iterations must be an integer >= 1, got 0"),
    (BASE + "[newton]\nmax_iteration = 3\n", "unknown key newton.max_iteration"),
    ('[problem]\ntype = "footing"\n[material]\ntype = "rve"\ntrial_mode = "continue"\n'
     'skip_strain_change = 1e-5\nsurrogate_ratio = 0.3\n', "cannot both be on"),
    (BASE + "[solver]\nx = 1\n", "unknown section [solver]"),
    (PROBLEM + "nx = 4.0\n" + MATERIAL, "problem.nx must be an integer"),
    (PROBLEM + "width = \"wide\"\n" + MATERIAL, "problem.width must be a number"),
    (PROBLEM + "width = -1.0\n" + MATERIAL, "problem.width must be > 0"),
    (PROBLEM + "platens = \"sticky\"\n" + MATERIAL, "problem.platens must be one of"),
    (PROBLEM + "[material]\ntype = \"linear_elastic\"\nworkers = true\n", "material.workers must be an integer"),
    (PROBLEM + "[material]\ntype = \"linear_elastic\"\npoisson = 0.5\n", "material.poisson must be <= 0.4999"),
    (PROBLEM + "nx = 3\n" + MATERIAL, "problem.nx must be even with smooth platens"),
    ("newton = 3\n" + BASE, "newton must be a section"),
    # nothing runs on defaults alone: a case names its problem and its material
    ("", "problem.type is required"),
    ("[problem]\nnx = 4\n" + MATERIAL, "problem.type is required"),
    (PROBLEM, "material.type is required"),
    ('[problem]\ntype = "torsion"\n' + MATERIAL,
     f"problem.type must be one of {', '.join(map(repr, problems.names()))}, got 'torsion'"),
    ("[problem]\ntype = 3\n" + MATERIAL, "problem.type must be one of"),
    ("[problem]\ntype = [\"biaxial\"]\n" + MATERIAL, "problem.type must be one of"),
    (PROBLEM + "surcharge = 1e5\n" + MATERIAL, "unknown key problem.surcharge"),  # a footing key
    # the sections and keys of earlier case files say where they went
    (BASE + "[geometry]\nnx = 4\n", "unknown section [geometry]: its keys are now in [problem]"),
    (BASE + "[boundary]\nplatens = \"rough\"\n", "unknown section [boundary]: its keys are now in [problem]"),
    (BASE + "[loading]\naxial_strain_increment = 1e-3\n",
     "unknown key loading.axial_strain_increment (now loading.increment)"),
    (BASE + "[loading]\ntarget_axial_strain = 0.01\n", "unknown key loading.target_axial_strain (now loading.target)"),
    (BASE + "[loading]\nincrement = 0.02\ntarget = 0.01\n", "loading.increment must be <= loading.target"),
    (BASE + "[newton]\nacceleration = \"none\"\naitken_start = 1.8\n",
     "newton.aitken_start must be 1 unless newton.acceleration is 'aitken', got 1.8 with 'none'"),
    (BASE + "[newton]\naitken_start = 20.0\n", "newton.aitken_start must be <= 10"),
])
def test_errors_name_the_key(tmp_path, text, message):
    with pytest.raises(CaseError) as err:
        cases.load(write(tmp_path, text))
    assert message in str(err.value)


def test_removed_keys_load_at_their_fixed_value_only(tmp_path):
    """A resolved case.toml of a run folder names every key, the removed ones too: at the value they
    are fixed at it still loads (and resumes); another value says the key was removed and why."""
    for key in cases.REMOVED:
        section, name = key.split(".")
        fixed = getattr(cases.SECTIONS[section], name)
        assert cases.load(write(tmp_path, BASE), [f"{key}={fixed!r}"]) == cases.load(write(tmp_path, BASE))
        with pytest.raises(CaseError, match=f"^{key} was removed: no case file, test or measurement"):
            cases.load(write(tmp_path, BASE), [f"{key}={2 * fixed!r}"])
    assert cases.Newton().cutback_factor == 0.5 and "cutback_factor" not in cases.to_dict(cases.Case(
        problem=problems.table("biaxial")()))["newton"]


def test_a_problem_declares_its_table_and_checks():
    """cases.py knows no problem by name: the registry gives each type's table and checks."""
    for kind in problems.names():
        table = problems.table(kind)
        assert table().type == kind and hasattr(problems.module(kind), "check")
    with pytest.raises(CaseError, match="newton.refine_drop must be 0 for this problem"):
        cases.from_dict({"problem": {"type": "footing", "control": "pressure"}, "material": {"type": "linear_elastic"},
                         "newton": {"refine_drop": 0.02}})


def test_defaults_and_int_to_float():
    case = cases.from_dict({"problem": {"type": "biaxial", "confining_pressure": 200000},
                            "material": {"type": "linear_elastic"}})
    assert case.problem.confining_pressure == 200000.0
    assert isinstance(case.problem.confining_pressure, float)
    assert dataclasses.replace(case.problem, confining_pressure=1e5) == problems.table("biaxial")()
    assert case.loading == cases.Loading() and case.newton == cases.Newton()
    footing = cases.from_dict({"problem": {"type": "footing"}, "material": {"type": "linear_elastic"}})
    assert footing.problem == problems.table("footing")()


def test_overrides_are_toml_values(tmp_path):
    path = write(tmp_path, PROBLEM + "nx = 4\n" + MATERIAL)
    case = cases.load(path, ["problem.nx=6", "problem.platens=rough", "newton.residual_rtol=1e-6",
                             'material.packing="a b.bin"'])
    assert case.problem.nx == 6
    assert case.problem.platens == "rough"
    assert case.newton.residual_rtol == 1e-6
    assert case.material.packing.endswith("a b.bin")
    with pytest.raises(CaseError, match="newton.max_cutbacks must be an integer"):
        cases.load(path, ["newton.max_cutbacks=two"])
    with pytest.raises(CaseError, match="unknown key loading.stepz"):
        cases.load(path, ["loading.stepz=3"])
    with pytest.raises(CaseError, match=r"unknown key loading.target_axial_strain \(now loading.target\)"):
        cases.load(path, ["loading.target_axial_strain=0.01"])
    with pytest.raises(CaseError, match="section.key=value"):
        cases.load(path, ["nx=3"])
    with pytest.raises(CaseError, match="problem.type is required"):
        cases.load(write(tmp_path, ""), ["problem.nx=4"])
    assert cases.load(write(tmp_path, ""), ["problem.type=biaxial", "material.type=linear_elastic"]).problem.nx == 8


def test_toml_writer_round_trips():
    case = cases.load(os.path.join(CASES, "biaxial_rough.toml"), ['material.packing="we\\"ird\\\\path"'])
    case = dataclasses.replace(case, newton=dataclasses.replace(case.newton, residual_rtol=1.25e-7))
    text = cases.to_toml(case)
    assert cases.from_dict(tomllib.loads(text)) == case


def test_cli_case_error_exits_2(capsys):
    assert main(["run", os.path.join(CASES, "tiny_elastic.toml"), "--set", "newton.max_iterations=0"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "newton.max_iterations must be an integer >= 1, got 0" in err
    assert main(["run", os.path.join(CASES, "no_such_case.toml")]) == 2


def test_cli_binary_and_empty_case_files_are_one_line_errors(tmp_path, capsys):
    binary, empty = tmp_path / "binary.toml", tmp_path / "empty.toml"
    binary.write_bytes(b"\x00\x01\xff\xfe")
    empty.write_text("")
    for path, message in ((binary, "not a text (UTF-8) TOML case file"), (empty, "problem.type is required")):
        assert main(["run", str(path), "--out", str(tmp_path / "never")]) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and message in err
    assert not (tmp_path / "never").exists()  # nothing ran


def test_cli_missing_packing_is_a_case_error(tmp_path, capsys):
    out = str(tmp_path / "run")
    assert main(["run", os.path.join(CASES, "demo.toml"), "--out", out,
                 "--set", f"material.packing={tmp_path / 'none.yade.bin'}"]) == 2
    assert "material.packing: file not found" in capsys.readouterr().err
