"""Loose points (material.loose_pressure, loose_stiffness; docs/loose.md): a 100-disk RVE unloaded
isotropically past zero mean stress and compressed again, through the driver (an RveMaterial of one
point on a real worker) against a direct DEM run of the same strain path in this process."""
import numpy as np
import pytest

from multiscale import cases
from multiscale.rve import loose_note, loose_points
from multiscale.tensors import mean_and_deviatoric
from tests.conftest import in_fresh_process
from tests.loose_path import FRACTION, PATH, STIFFNESS, direct_path, driver_path


@in_fresh_process
def test_an_rve_unloaded_past_zero_stress_is_loose_and_recovers_on_reloading(shipped_rve100):
    (s0, d0), rows = driver_path()
    p0 = -mean_and_deviatoric(s0)[0]
    s0_direct, direct = direct_path()
    np.testing.assert_array_equal(s0, s0_direct)
    p = np.array([-mean_and_deviatoric(r["stress"])[0] for r in rows])
    loose = np.array([r["loose"] for r in rows])
    for r, dem in zip(rows, direct):
        # the stress is the DEM's, loose or not (nothing clamped): the worker's path is the direct one
        np.testing.assert_array_equal(r["stress"], dem["stress"])
        assert r["contacts"] == dem["contacts"] and r["micro_loose"] == r["loose"]
        # a point without a contact answers the regularising tangent, every other one the DEM's
        np.testing.assert_array_equal(r["tangent"], STIFFNESS * d0 if dem["contacts"] == 0 else dem["tangent"])
        if dem["contacts"] == 0:  # without a contact: no stress at all (YADE's ratio NaN), and loose
            assert r["loose"] and np.all(r["stress"] == 0.0) and np.isnan(dem["unbalanced"])
    np.testing.assert_array_equal(loose, p <= FRACTION * p0)
    # the path goes through contactless states, and through loose ones with a few contacts that the
    # quasi-static check (max_unbalanced 0.02) would have stopped
    assert sum(d["contacts"] == 0 for d in direct) >= 3
    assert any(r["loose"] and d["contacts"] > 0 and d["unbalanced"] > 0.02 for r, d in zip(rows, direct))
    # unloaded: confined, then loose; reloaded: confined again, its compression back past p0 at -2e-3
    first, last = np.flatnonzero(loose)[[0, -1]]
    assert not loose[:first].any() and loose[first:last + 1].all() and not loose[last + 1:].any()
    assert PATH[first] > 0 and PATH[last + 1] < 0
    assert p[-1] > p0 and direct[-1]["contacts"] > 100
    # the log's words: when the point became loose and when it was confined again
    notes = [r["note"] for r in rows]
    assert notes[first] == "1 loose RVE points; became loose 1 [0], confined again 0 []"
    assert notes[last + 1] == "0 loose RVE points; became loose 0 [], confined again 1 [0]"
    assert all(n.startswith("1 loose RVE points; became loose 0") for n in notes[first + 1:last + 1])
    assert all(n == "" for i, n in enumerate(notes) if i < first or i > last + 1)


def test_loose_points_and_their_log_words():
    initial = np.tile([-1e5, -1e5, 0.0], (4, 1))
    stress = np.array([[-1e5, -1e5, 0.0], [0.0, 0.0, 0.0], [-1e3, -1e3, 5e2], [-1.2e3, -0.9e3, 0.0]])
    np.testing.assert_array_equal(loose_points(stress, initial, 0.01), [False, True, True, False])
    np.testing.assert_array_equal(loose_points(stress, initial, 0.0), [False, True, False, False])
    none = np.zeros(8, dtype=bool)
    assert loose_note(none, none) == ""
    after = np.arange(8) >= 1
    assert loose_note(none, after) == "7 loose RVE points; became loose 7 [1, 2, 3, 4, 5, ...], confined again 0 []"
    assert loose_note(after, none) == "0 loose RVE points; became loose 0 [], confined again 7 [1, 2, 3, 4, 5, ...]"


@pytest.mark.parametrize("key, value, message", [
    ("loose_stiffness", 0.0, "material.loose_stiffness must be > 0"),
    ("loose_stiffness", 1.5, "material.loose_stiffness must be <= 1"),
    ("loose_pressure", -0.1, "material.loose_pressure must be >= 0"),
    ("loose_pressure", 2.0, "material.loose_pressure must be <= 1"),
])
def test_loose_keys_are_validated(key, value, message):
    with pytest.raises(cases.CaseError, match=message):
        cases.from_dict({"problem": {"type": "biaxial"}, "material": {"type": "rve", key: value}})


def test_docs_loose_numbers_are_the_bench_files():
    """docs/loose.md's figures of the unload-reload path, from docs/loose/unload_reload.{json,csv}."""
    import csv
    import json
    import os
    from tests.conftest import ROOT
    with open(os.path.join(ROOT, "docs", "loose", "unload_reload.json")) as f:
        j = json.load(f)
    with open(os.path.join(ROOT, "docs", "loose", "unload_reload.csv"), newline="") as f:
        rows = list(csv.DictReader(f))[1:]
    with open(os.path.join(ROOT, "docs", "loose.md")) as f:
        md = f.read()
    stopped = [r for r in rows if r["loose"] == "1" and r["contacts"] != "0" and float(r["unbalanced_direct"]) > 0.02]
    assert len(stopped) == j["loose_with_contacts_above_max_unbalanced"]
    assert j["steps_loose"] == sum(r["loose"] == "1" for r in rows)
    assert j["steps_without_contact"] == sum(r["contacts"] == "0" for r in rows)
    for words in (f"p₀ = {j['p0'] / 1e3:.1f} kPa",
                  f"largest difference of p and of q **{j['max_abs_p_driver_minus_direct']:.1f} Pa**",
                  f"{j['steps_loose']} of the {j['steps']} steps",
                  f"from an extension of {1e3 * j['first_loose_strain_xx']:.1f}·10⁻³",
                  f"| without a contact | {j['steps_without_contact']} steps",
                  f"| {len(stopped)} step ({stopped[0]['contacts']} contacts, unbalanced-force ratio "
                  f"{float(stopped[0]['unbalanced_direct']):.2f} ",
                  f"at {1e3 * j['confined_again_strain_xx']:.1f}·10⁻³ on reloading, "
                  f"p = {j['p_confined_again'] / 1e3:.1f} kPa",
                  f"at zero strain p = {j['p_at_zero_strain_reloaded'] / 1e3:.1f} kPa",
                  f"at −2·10⁻³ {j['p_end'] / 1e3:.1f} kPa",
                  f"at most {1e3 * j['max_speed_without_contact']:.1f} mm/s",
                  f"a drift of {1e6 * j['drift_per_dem_step_without_contact']:.2f} µm per DEM"):
        assert words in md, words
    assert j["max_abs_p_driver_minus_direct"] == 0.0 and j["max_abs_q_driver_minus_direct"] == 0.0


def test_the_solver_logs_the_loose_note_and_records_the_ratio_of_points_that_have_one(tmp_path):
    """The solver's side (a linear-elastic double for the plumbing; the notes and NaN ratios are what an
    RveMaterial gives, tests above): a run.log line per step with loose points, none without."""
    import csv
    import os
    from multiscale.material import LinearElastic
    from multiscale.run import build_model, run_case
    from tests.test_solver import TINY, Delegating

    class Loosening(Delegating):
        def __init__(self, n):
            self.inner = LinearElastic(n, 1e8, 0.3, initial_stress=(-1e5, -1e5, 0.0))
            self.commits, self.loose_note, self.diagnostics = 0, "", {}

        def evaluate(self, de):
            unb = np.full(len(de), 0.01)
            unb[0] = np.nan if self.commits == 1 else 0.5  # point 0: contactless in step 2
            self.diagnostics = {"dem_steps": np.full(len(de), 3), "unbalanced": unb}
            return self.inner.evaluate(de)

        def commit(self):
            self.inner.commit()
            self.commits += 1
            self.loose_note = "1 loose RVE points; became loose 1 [0], confined again 0 []" if self.commits == 2 else ""

    case = cases.load(TINY, ["loading.target=0.003"])
    out = str(tmp_path / "run")
    run_case(case, out, material=Loosening(build_model(case).n_points), console=False)
    with open(os.path.join(out, "run.log")) as f:
        lines = [ln for ln in f if "loose RVE points" in ln]
    assert len(lines) == 1
    assert lines[0].rstrip().endswith("step 2: 1 loose RVE points; became loose 1 [0], confined again 0 []")
    with open(os.path.join(out, "platen.csv"), newline="") as f:
        assert [float(r["max_unbalanced"]) for r in csv.DictReader(f)] == [0.5, 0.01, 0.5]


def test_docs_loose_footing_numbers_are_the_bench_files():
    """docs/loose.md's footing figures, from docs/loose/footing_compare.json and footing_new.csv."""
    import csv
    import json
    import os
    from tests.conftest import ROOT
    with open(os.path.join(ROOT, "docs", "loose", "footing_compare.json")) as f:
        cmp = json.load(f)
    with open(os.path.join(ROOT, "docs", "loose", "footing_new.csv"), newline="") as f:
        last = list(csv.DictReader(f))[-1]
    with open(os.path.join(ROOT, "docs", "loose.md")) as f:
        md = f.read()
    assert cmp["identical"] and cmp["rows"] == [28, 28] and not cmp["differing_cells"]
    assert "max_unbalanced" in cmp["columns_compared"] and "wall_time_s" not in cmp["columns_compared"]
    assert last["loose_points"] == "1" and last["step"] == "28"
    for words in (f"`footing.csv`, {cmp['rows'][0]} rows", f"Gauss point {last['lowest_p_point']} at the last step",
                  f"(p = {float(last['lowest_p']):.1f} Pa on {last['lowest_p_contacts']} contacts)",
                  f"became loose 1 [{last['lowest_p_point']}]"):
        assert words in md, words


def test_docs_loose_footing_to_10pc_numbers_are_the_bench_file():
    import csv
    import os
    from tests.conftest import ROOT
    with open(os.path.join(ROOT, "docs", "loose", "footing_10pc.csv"), newline="") as f:
        rows = list(csv.DictReader(f))
    with open(os.path.join(ROOT, "docs", "loose.md")) as f:
        md = f.read()
    assert float(rows[-1]["settlement_ratio"]) == 0.1 and all(r["cutbacks"] == "0" for r in rows)
    first = next(r["step"] for r in rows if r["loose_points"] not in ("", "0"))
    for words in (f"**10 % of B in {len(rows)} steps with no cut-back**",
                  f"pressure of {float(rows[-1]['bearing_pressure']) / 1e3:.0f} kPa",
                  f"Point 494 is loose from step {first} on",
                  f"{rows[-1]['loose_points']} loose points\nat 10 %",
                  f"at most {max(int(r['points_without_contact']) for r in rows)} of them without a contact"):
        assert words in md, words
