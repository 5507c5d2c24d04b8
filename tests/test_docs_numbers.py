"""The headline numbers of the README and the results pages, recomputed from the committed files.

Each check finds a row of a markdown table by its first cell (or a phrase in the text), reads the
numbers it shows, and compares each with the value recomputed from the files under docs/ and
tests/data/ at the precision the text shows it: a number that drifts from its file fails here.
Reads files only (no YADE, no run); the links between the docs are checked too.
"""
import csv
import glob
import json
import math
import os
import re
import tomllib

import numpy as np
import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
DOCS = os.path.join(ROOT, "docs")
PAPER = os.path.join(DOCS, "paper")
NUMBER = re.compile(r"[-+]?\d+(?:\.\d+)?")


def text(rel):
    with open(os.path.join(ROOT, rel), encoding="utf-8") as f:
        return f.read()


def read_csv(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def columns(path):
    rows = read_csv(path)
    return {k: np.array([float(r[k]) if r[k] != "" else np.nan for r in rows]) for k in rows[0]}


def row(md, label, width=None):
    """The cells after the first of the one table row whose first cell is label (and, where given,
    that has width cells in all)."""
    found = []
    for line in md.splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if line.lstrip().startswith("|") and cells[0] == label and width in (None, len(cells)):
            found.append(cells[1:])
    assert len(found) == 1, f"{len(found)} table rows labelled {label!r}"
    return found[0]


def shown(cell):
    """The numbers a cell shows, in order (unicode minus, thousands groups "534 022"; "L2" is a name)."""
    cell = cell.replace("\u2212", "-").replace("L2", "L")
    cell = re.sub(r"(?<=\d) (?=\d{3}(?!\d))", "", cell)
    return NUMBER.findall(cell)


def check(strings, values, where):
    """Each shown number equals its value to the last digit shown."""
    assert len(strings) == len(values), f"{where}: shows {strings}, expected {len(values)} numbers"
    for s, v in zip(strings, values):
        decimals = len(s.split(".")[1]) if "." in s else 0
        assert abs(float(s) - v) <= 0.5 * 10.0 ** -decimals + 1e-9, f"{where}: shows {s}, the files give {v:.6g}"


def check_row(md, label, *per_column, where="", width=None):
    cells = row(md, label, width)
    for i, values in enumerate(per_column):
        if values is not None:
            check(shown(cells[i]), values, f"{where} {label!r} column {i + 1}")


def check_phrase(md, pattern, values, where=""):
    """The numbers a phrase of the text shows (its line breaks read as spaces)."""
    m = re.search(pattern, re.sub(r"\s+", " ", md))
    assert m, f"{where}: no text matches {pattern!r}"
    check(list(m.groups()), values, f"{where} {pattern!r}")


# ---- the committed runs ----------------------------------------------------------------------

def n_points(folder):
    """Gauss points of a biaxial run: 2 x 2 per element of its nx x ny mesh."""
    with open(os.path.join(folder, "case.toml"), "rb") as f:
        p = tomllib.load(f)["problem"]
    return p["nx"] * p["ny"] * 4


def run(name):
    """What the pages show of a run folder under docs/paper/, from its platen.csv, case.toml and
    run_summary.json."""
    folder = os.path.join(PAPER, name)
    r = columns(os.path.join(folder, "platen.csv"))
    with open(os.path.join(folder, "case.toml"), "rb") as f:
        case = tomllib.load(f)
    with open(os.path.join(folder, "run_summary.json")) as f:
        segs = json.load(f)["segments"]
    s = -r["platen_stress"] / 1e3
    peak = int(np.argmax(s))
    it = r["newton_iterations"]
    dem = float(np.sum(r["dem_steps_total"]))
    increment = case["loading"]["increment"]
    pass_of = lambda k: len(s) * n_points(folder) * (math.ceil(k * increment) + 1)  # noqa: E731
    return {
        "strain": r["axial_strain"], "stress": s,
        "peak": s[peak], "peak_strain": 100 * r["axial_strain"][peak], "final": s[-1],
        "iterations": it.mean(), "pre_peak": it[:peak + 1].mean(), "post_peak": it[peak + 1:].mean(),
        "iterations_max": it.max(), "carried": np.nansum(r["carried"]), "cutbacks": np.sum(r["cutbacks"]),
        "residual_post_peak": np.nanmedian(r["residual"][peak + 1:]),
        "dem_m": dem / 1e6, "passes_1e5": dem / pass_of(1e5),
        "passes_own": dem / pass_of(case["material"]["dem_steps_per_strain"]),
        "seconds": sum(g["run_seconds"] for g in segs), "minutes": sum(g["run_seconds"] for g in segs) / 60,
        "waiting": sum(g["wall_seconds"] for g in segs), "output": sum(g["output_seconds"] for g in segs),
        "ms_per_dem_step": 1e3 * sum(g["dem_seconds"] for g in segs) / dem,
        "load_balance": [g["load_balance"] for g in segs],
    }


@pytest.fixture(scope="module")
def runs():
    return {n: run(n) for n in ("smooth", "rough", "smooth-a037625", "rough-a037625", "smooth-debian13",
                                "rough-debian13", "smooth-reference", "rough-reference")}


@pytest.fixture(scope="module")
def summary():
    with open(os.path.join(PAPER, "summary.json")) as f:
        return json.load(f)


def curve(name):
    rows = [r for r in read_csv(os.path.join(PAPER, "platen_curves.csv")) if r["curve"] == name]
    return np.array([float(r["axial_strain"]) for r in rows]), np.array([float(r["platen_stress_kpa"]) for r in rows])


def at(name, strain):
    e, s = curve(name)
    return float(np.interp(strain, e, s))


def element_test():
    r = columns(os.path.join(PAPER, "element_test-debian12.csv"))
    s1, s3 = -r["axial_stress"] / 1e3, -r["lateral_stress"] / 1e3
    p = int(np.argmax(s1))
    return {"e0": r["void_ratio"][0], "peak": s1[p], "peak_strain": 100 * r["axial_strain"][p],
            "end": s1[-1], "end_strain": 100 * r["axial_strain"][-1],
            "phi": math.degrees(math.asin((s1[p] - s3[p]) / (s1[p] + s3[p])))}


def bands(summary, case):
    return [round(b["inclination_deg"]) for b in summary[case]["bands"]]


def compared(run_folder, against_folder):
    """One row of paper/reference.csv, in percent: L2, peak, stress at 10 %."""
    for r in read_csv(os.path.join(PAPER, "reference.csv")):
        if r["run_files"] == f"docs/paper/{run_folder}" and r["against_files"] == f"docs/paper/{against_folder}":
            return [100 * float(r["l2"]), 100 * float(r["peak"]), 100 * float(r["stress_at_10pc"])]
    raise AssertionError(f"no row of reference.csv compares {run_folder} with {against_folder}")


def onset(folder):
    for r in read_csv(os.path.join(PAPER, "onset.csv")):
        if r["files"] == f"docs/paper/{folder}":
            return 100 * float(r["strain_at_90pc_of_peak"])
    raise AssertionError(f"no row of onset.csv for {folder}")


def reduced_curve():
    with open(os.path.join(ROOT, "tests", "data", "reduced_curve.json")) as f:
        return json.load(f)


# ---- README.md and docs/paper.md: the same headline rows -------------------------------------

@pytest.mark.parametrize("page", ["README.md", "docs/paper.md"])
def test_headline_rows_match_the_runs(page, runs, summary):
    md, sm, ro = text(page), runs["smooth"], runs["rough"]
    check_row(md, "peak platen stress", None, [sm["peak"], sm["peak_strain"], ro["peak"], ro["peak_strain"]], where=page)
    check_row(md, "stress at 10 %", None, [sm["final"], ro["final"]], where=page)
    check_row(md, "band pattern at 10 %", None, bands(summary, "smooth") + bands(summary, "rough"), where=page)
    check_row(md, "Newton iterations per step", None, [sm["iterations"], ro["iterations"]], where=page)
    check_row(md, "wall time per case, 2 cores", None, [sm["minutes"], ro["minutes"]], where=page)
    assert abs(sm["strain"][-1] - 0.1) < 1e-9 and abs(ro["strain"][-1] - 0.1) < 1e-9  # "at 10 %" is the last step


def test_readme_accuracy_and_carried_steps(runs):
    md, sm, ro = text("README.md"), runs["smooth"], runs["rough"]
    check_row(md, "carried steps, cut-backs", None, [sm["carried"], sm["cutbacks"], ro["carried"], ro["cutbacks"]])
    check_row(md, "distance from a stricter reference run (L2)", None,
              [compared("smooth", "smooth-reference")[0], compared("rough", "rough-reference")[0]])
    check_phrase(md, r"A slower host took (\d+\.\d) and (\d+\.\d) min a case",
                 [runs["smooth-a037625"]["minutes"], runs["rough-a037625"]["minutes"]])


def test_usage_gives_the_make_paper_time_and_the_regression_tolerance_from_the_files(runs):
    usage, rc = text("docs/usage.md"), reduced_curve()
    check_phrase(usage, r"(\d+\.\d+) % over the first 1 % of strain, (\d+\.\d+) % over the whole curve",
                 [100 * rc["early_tolerance"], 100 * rc["tolerance"]])
    check_phrase(usage, r"\((\d+\.\d) and (\d+\.\d) min, `docs/paper/\{smooth,rough\}/run_summary.json`; "
                 r"(\d+\.\d) and (\d+\.\d) min on a slower host",
                 [runs["smooth"]["minutes"], runs["rough"]["minutes"],
                  runs["smooth-a037625"]["minutes"], runs["rough-a037625"]["minutes"]])


# ---- docs/paper.md ---------------------------------------------------------------------------

def test_paper_table_against_the_paper(runs, summary):
    md, et = text("docs/paper.md"), element_test()
    smooth, rough, dem = "FEMxDEM, smooth platens", "FEMxDEM, rough platens", "pure DEM element test"
    check_row(md, "e₀ of the RVE", None, [et["e0"]])
    check_row(md, "pure-DEM element test: peak, at the end", None,
              [et["peak"], et["peak_strain"], et["end"], et["end_strain"], et["phi"],
               summary["element_test"]["max_dilatancy_angle_deg"]])
    check_row(md, "smooth, pre-peak against pure DEM", None,
              [at(smooth, 0.005), at(dem, 0.005), 0.5, at(smooth, 0.01), at(dem, 0.01), 1])
    check_row(md, "initial stiffness", None, [at(rough, 0.005), at(smooth, 0.005), 0.5, at(rough, 0.01), at(smooth, 0.01), 1])
    check_row(md, "post-peak, smooth against pure DEM", None,
              [at(smooth, 0.06), at(dem, 0.06), 6, at(smooth, 0.1), at(dem, 0.1), 10])
    p = summary["band_predictions_deg"]
    check_row(md, "band inclination, predicted from the element test", None, [p["mohr_coulomb"], p["arthur"], p["roscoe"]])
    check_phrase(md, r"depart from ours by up to (\d+\.\d) %", [100 * reduced_curve()["seed_departure"]])
    check_phrase(md, r"ended\s+(\d+\.\d+) % apart there", [abs(compared("smooth-twin", "smooth-k1e5")[2])])
    # summary.json, which make figures writes, says the same as the files recomputed here
    for case in ("smooth", "rough"):
        assert abs(summary[case]["peak_stress"] / 1e3 - runs[case]["peak"]) < 1e-6
        assert abs(summary[case]["final_stress"] / 1e3 - runs[case]["final"]) < 1e-6
        assert summary[case]["carried_steps"] == runs[case]["carried"]


def test_paper_time_per_case(runs):
    md, sm, ro = text("docs/paper.md"), runs["smooth"], runs["rough"]
    check_row(md, "wall time, start to end", [sm["minutes"], sm["seconds"]], [ro["minutes"], ro["seconds"]])
    check_row(md, "of which waiting for RVE trials, output", [sm["waiting"], sm["output"]], [ro["waiting"], ro["output"]])
    check_row(md, "DEM steps", [sm["dem_m"]], [ro["dem_m"]])
    check_row(md, "DEM passes per step, of k = 10⁵'s (of its own)",
              [sm["passes_1e5"], sm["passes_own"]], [ro["passes_1e5"], ro["passes_own"]])
    check_row(md, "the workers' cost per DEM step", [sm["ms_per_dem_step"]], [ro["ms_per_dem_step"]])
    check_row(md, "Newton iterations per step (before the peak, after it, most)",
              [sm["iterations"], sm["pre_peak"], sm["post_peak"], sm["iterations_max"]],
              [ro["iterations"], ro["pre_peak"], ro["post_peak"], ro["iterations_max"]])
    check_row(md, "carried steps, cut-backs, resumes", [sm["carried"], sm["cutbacks"], 0], [ro["carried"], ro["cutbacks"], 0])
    check_row(md, "load balance of the two workers", sm["load_balance"], ro["load_balance"])
    a, b = runs["smooth-a037625"], runs["rough-a037625"]
    check_row(md, "the same bits from a fresh clone on a slower host (`paper/*-a037625/`)",
              [a["minutes"], a["ms_per_dem_step"]], [b["minutes"], b["ms_per_dem_step"]])
    c, d = runs["smooth-debian13"], runs["rough-debian13"]
    check_row(md, "on Debian 13 (YADE 2025.2, dolfinx 0.9.0; `paper/*-debian13/`)",
              [c["minutes"], c["ms_per_dem_step"], c["iterations"]], [d["minutes"], d["ms_per_dem_step"], d["iterations"]])
    for case in ("smooth", "rough"):  # the same bits: every column of platen.csv but the wall times
        x, y = runs[case], runs[f"{case}-a037625"]
        assert np.array_equal(x["stress"], y["stress"]) and x["iterations"] == y["iterations"]


ACCURACY = [  # (case, the run's label and folder, the label and folder it is compared against)
    ("smooth", "`make paper`", "smooth", "reference", "smooth-reference"),
    ("smooth", "twin", "smooth-k5e4-twin", "reference", "smooth-reference"),
    ("smooth", "`make paper`", "smooth", "twin", "smooth-k5e4-twin"),
    ("smooth", "Debian 13", "smooth-debian13", "`make paper`", "smooth"),
    ("rough", "`make paper`", "rough", "reference", "rough-reference"),
    ("rough", "twin", "rough-k5e4-twin", "reference", "rough-reference"),
    ("rough", "`make paper`", "rough", "twin", "rough-k5e4-twin"),
    ("rough", "Debian 13", "rough-debian13", "`make paper`", "rough"),
]


def test_paper_accuracy_table_is_reference_csv():
    lines = [line for line in text("docs/paper.md").splitlines() if line.startswith("| smooth |") or line.startswith("| rough |")]
    table = {}
    for line in lines:
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if len(cells) == 7:
            table[tuple(cells[:3])] = cells[3:6]
    for case, label, folder, against_label, against in ACCURACY:
        cells = table.get((case, label, against_label))
        assert cells, f"docs/paper.md has no accuracy row {case} / {label} / {against_label}"
        check([n for c in cells for n in shown(c)], compared(folder, against), f"accuracy {case} {label} vs {against_label}")


def test_paper_reference_runs_and_onsets(runs):
    md, sr, rr = text("docs/paper.md"), runs["smooth-reference"], runs["rough-reference"]
    assert len(sr["stress"]) == len(rr["stress"]) == 200
    check_row(md, "Newton iterations per step (of 200 steps)", [sr["iterations"]], [rr["iterations"]])
    check_row(md, "carried steps", [sr["carried"]], [rr["carried"]])
    check_row(md, "median residual of the accepted steps past the peak (`make paper`'s)",
              [sr["residual_post_peak"], runs["smooth"]["residual_post_peak"]],
              [rr["residual_post_peak"], runs["rough"]["residual_post_peak"]])
    check_row(md, "wall time, start to end (`run_summary.json`)", [sr["minutes"]], [rr["minutes"]])
    for case in ("smooth", "rough"):
        check_row(md, case, *[[onset(f)] for f in (case, f"{case}-k5e4-twin", f"{case}-check0.05",
                                                     f"{case}-half-step", f"{case}-reference")],
                  where="onset", width=6)
    check_phrase(md, r"a twin lies (\d+\.\d+) % \(smooth\) and (\d+\.\d+) % \(rough\)",
                 [compared("smooth", "smooth-k5e4-twin")[0], compared("rough", "rough-k5e4-twin")[0]])


# ---- docs/speed_accuracy.md and docs/scaling.md ----------------------------------------------

CHART = {  # label in the page: variant in speed_accuracy/runs.csv
    "reference (step 5e-4, k 2e5, displacement tolerance 5e-3)": "reference",
    "the paper cases' settings then (step 1e-3, k 1e5, continue trials, Aitken)": "default",
    "rollback trials (exact)": "rollback",
    "perturbation tangent (probe 1e-4)": "tangent=perturbation",
    "fixed initial tangent": "tangent=initial",
    "skip RVEs whose increment changed < 1e-5": "skip=1e-5",
    "residual criterion (tolerance 1e-2, cap 0.03)": "criterion=residual",
    "no Aitken": "no-aitken",
    "Anderson mixing (depth 5)": "anderson",
    "fixed 3 iterations per step, rest carried": "fixed-3-iterations",
    "load step 2e-3": "step=2e-3",
    "k = 5e4": "k=5e4",
    "RVEs of 400 disks (another problem)": "rve=400",
}


def test_speed_accuracy_chart_is_runs_csv():
    md = text("docs/speed_accuracy.md")
    runs_csv = {r["variant"]: r for r in read_csv(os.path.join(DOCS, "speed_accuracy", "runs.csv"))}
    for label, variant in CHART.items():
        r = runs_csv[variant]
        errors = [None, None] if variant == "reference" else [[100 * float(r["l2_error"])], [100 * float(r["peak_error"])]]
        check_row(md, label, [float(r["dem_steps"])], [float(r["newton_iterations"])], *errors, where="chart")
    check_phrase(md, r"departs from itself by (\d+\.\d) % \(L2\)", [100 * reduced_curve()["perturbed_l2"]])
    check_phrase(md, r"moves the curve by up to\s+(\d+\.\d) %", [100 * reduced_curve()["seed_departure"]])


def test_speed_accuracy_levers_are_levers_csv():
    md = text("docs/speed_accuracy.md")
    lv = {r["variant"]: r for r in read_csv(os.path.join(DOCS, "speed_accuracy", "levers.csv"))}
    f = lambda v, k: float(lv[v][k])  # noqa: E731
    b, p, i = "before", "predictor", "inertial"
    check_row(md, "the predictor (`newton.predictor = \"previous\"`)",
              [100 * (1 - f(p, "dem_passes_per_step") / f(b, "dem_passes_per_step")), f(b, "dem_passes_per_step"),
               f(p, "dem_passes_per_step"), 100 * (1 - f(p, "newton_iterations_mean") / f(b, "newton_iterations_mean")),
               f(b, "newton_iterations_mean"), f(p, "newton_iterations_mean"), f(p, "carried_steps"), f(b, "carried_steps")])
    check_row(md, "the inertial strain rate",
              [100 * (1 - f(i, "dem_passes_per_step") / f(p, "dem_passes_per_step")), f(p, "dem_passes_per_step"),
               f(i, "dem_passes_per_step"), f(p, "newton_iterations_mean"), f(i, "newton_iterations_mean")])
    usage = text("docs/usage.md")
    check_phrase(usage, r"cut the DEM steps by (\d+) % and the iterations by (\d+) %, and the carried steps from (\d+) to (\d+)",
                 [100 * (1 - f(p, "dem_passes_per_step") / f(b, "dem_passes_per_step")),
                  100 * (1 - f(p, "newton_iterations_mean") / f(b, "newton_iterations_mean")),
                  f(b, "carried_steps"), f(p, "carried_steps")])


def dem_steps(folder):
    return float(np.sum(columns(os.path.join(PAPER, folder, "platen.csv"))["dem_steps_total"]))


def test_speed_accuracy_paper_size_levers_are_the_runs():
    md = text("docs/speed_accuracy.md")
    fewer = lambda a, b: 100 * (1 - dem_steps(a) / dem_steps(b))  # noqa: E731
    check_row(md, "quasi-static check at 0.1 instead of 0.05",
              [fewer("smooth-unbalanced", "smooth-check0.05"), fewer("rough-unbalanced", "rough-check0.05"),
               compared("smooth-unbalanced", "smooth-check0.05")[0], compared("rough-unbalanced", "rough-check0.05")[0],
               0.05, compared("smooth-spread", "smooth-check0.05")[0], compared("rough-spread", "rough-check0.05")[0]], None)
    check_row(md, "k = 5·10⁴ at p₀ instead of 7·10⁴",
              [fewer("smooth", "smooth-d273299"), fewer("rough", "rough-d273299"),
               dem_steps("smooth") / 1e6, dem_steps("smooth-d273299") / 1e6,
               dem_steps("rough") / 1e6, dem_steps("rough-d273299") / 1e6], None)
    check_row(md, "`newton.accept_stalled`", [run("smooth-d273299")["pre_peak"], run("smooth-k7e4")["pre_peak"],
                                              run("smooth-k7e4-twin")["pre_peak"]], None)
    check_phrase(md, r"the smooth band's onset from (\d+\.\d+) % to (\d+\.\d+) % of strain \(the reference: (\d+\.\d+) %\)",
                 [onset("smooth-check0.05"), onset("smooth-half-step"), onset("smooth-reference")])


def test_scaling_rebalance_times_are_the_run_summaries():
    t = {}
    for arm in ("on", "off"):
        with open(os.path.join(DOCS, "scaling", "rebalance-reduced", arm, "run_summary.json")) as f:
            t[arm] = sum(g["run_seconds"] for g in json.load(f)["segments"])
    check_phrase(text("docs/scaling.md"), r"Rebalanced, the run took (\d+\.\d) s against (\d+\.\d) s", [t["on"], t["off"]])


# ---- every page ------------------------------------------------------------------------------

def pages():
    return ["README.md"] + sorted(os.path.relpath(p, ROOT) for p in glob.glob(os.path.join(DOCS, "**", "*.md"), recursive=True))


def slug(heading):
    return re.sub(r"[^\w\- ]", "", heading.strip().lower()).replace(" ", "-")


@pytest.mark.parametrize("page", pages())
def test_links_resolve(page):
    md = text(page)
    for target in re.findall(r"\]\(([^)\s]+)\)", md):
        if re.match(r"[a-z]+://", target):
            continue
        path, _, anchor = target.partition("#")
        dest = os.path.normpath(os.path.join(ROOT, os.path.dirname(page), path)) if path else os.path.join(ROOT, page)
        assert os.path.exists(dest), f"{page}: link {target} does not resolve"
        if anchor:
            headings = [slug(h) for h in re.findall(r"^#+ (.*)$", text(os.path.relpath(dest, ROOT)), re.M)]
            assert anchor in headings, f"{page}: no heading #{anchor} in {path}"


@pytest.mark.parametrize("page", ["README.md", "docs/paper.md", "docs/speed_accuracy.md"])
def test_results_pages_are_short_and_name_no_commit(page):
    md = text(page)
    assert len(md.splitlines()) <= 160, f"{page} has {len(md.splitlines())} lines"
    # a commit hash on its own (a folder named after the commit it ran on, `paper/*-a037625/`, is a file name)
    hashes = [h for h in re.findall(r"(?<![\w\-/*.])[0-9a-f]{7,40}(?![\w])", md) if re.search(r"[a-f]", h) and re.search(r"\d", h)]
    assert not hashes, f"{page} names commits: {hashes}"


def same_as_shown(cell, value, where):
    """A table cell ("8.54e-03", "1.0375", "" for none) equals value to its last digit shown."""
    if value is None:
        assert cell == "", f"{where}: shows {cell!r}, expected nothing"
        return
    mantissa, _, exponent = cell.partition("e")
    decimals = len(mantissa.split(".")[1]) if "." in mantissa else 0
    scale = 10.0 ** int(exponent or 0)
    assert abs(float(cell) - value) <= 0.5 * 10.0 ** -decimals * scale * (1 + 1e-9), \
        f"{where}: shows {cell}, the file gives {value:.6g}"


def test_triaxial_tables_are_the_benches_files():
    md = text("docs/triaxial.md")
    with open(os.path.join(DOCS, "triaxial", "lame_sphere.json")) as f:
        lame = json.load(f)
    curved, straight = lame["curved_10_node"], lame["straight_4_node_geometry"]
    for i, (c, s) in enumerate(zip(curved["rows"], straight["rows"])):
        label = f"{c['h']:g}"
        rates = (curved["successive_rates"][i - 1], straight["successive_rates"][i - 1]) if i else (None, None)
        for cell, value in zip(row(md, label, 7), (c["cells"], c["size"], c["error"], rates[0], s["error"], rates[1])):
            same_as_shown(cell, value, f"docs/triaxial.md row {label}")
    check_phrase(md, r"fitted over all five:\s+(\S+)\)", [curved["fitted_rate"]], "docs/triaxial.md")
    check_phrase(md, r"bounds it \(fitted: (\S+)\)", [straight["fitted_rate"]], "docs/triaxial.md")
    with open(os.path.join(DOCS, "triaxial", "lame_sphere_debian13.json")) as f:
        d13 = json.load(f)
    c13, s13 = d13["curved_10_node"], d13["straight_4_node_geometry"]
    check_phrase(md, r"orders are (\S+), (\S+), (\S+), (\S+) \(curved, fitted (\S+)\)",
                 c13["successive_rates"] + [c13["fitted_rate"]], "docs/triaxial.md")
    check_phrase(md, r"and (\S+), (\S+), (\S+), (\S+) \(straight-sided, fitted (\S+)\)",
                 s13["successive_rates"] + [s13["fitted_rate"]], "docs/triaxial.md")
    with open(os.path.join(DOCS, "triaxial", "elastic.json")) as f:
        elastic = json.load(f)
    for r in elastic["smooth"]:
        values = (r["gauss_points"], r["axial_stress_error"], r["lateral_stress_error"], r["volumetric_strain_error"])
        for cell, value in zip(row(md, r["specimen"], 5), values):
            same_as_shown(cell, value, f"docs/triaxial.md smooth {r['specimen']}")
    for r in elastic["rough"]:
        for cell, value in zip(row(md, r["specimen"], 4), (r["gauss_points"], r["modulus_over_young"],
                                                           r["lateral_stress_over_p"])):
            same_as_shown(cell, value, f"docs/triaxial.md rough {r['specimen']}")
    check_phrase(md, r"oedometric M = (\S+) E", [elastic["rough"][0]["oedometric_over_young"]], "docs/triaxial.md")


def check_adaptivity_tables(md, reduced, runs, where):
    """The reduced and paper-size rows of a page against their csv files."""
    pct = lambda r, k: [100 * float(r[k])]  # noqa: E731
    for r in read_csv(reduced):
        spread = [float(r["l2_over_spread"])] if r["tolerance"] != "twin" else None
        check_row(md, f"{r['case']} {r['tolerance']}", pct(r, "dem_work_ratio"), pct(r, "active_share_mean"),
                  pct(r, "l2"), spread, pct(r, "peak"), pct(r, "stress_at_end"), where=f"{where} reduced")
    for r in read_csv(runs):
        check_row(md, f"paper {r['case']} {r['tolerance']}", pct(r, "dem_work_ratio"), pct(r, "active_share_mean"),
                  [float(r["wall_s"]) / 60], pct(r, "l2"), [float(r["l2_over_spread"])], pct(r, "peak"),
                  pct(r, "stress_at_10pc"), where=f"{where} paper size")


def test_adaptivity_tables_are_its_csv_files():
    md = text("docs/adaptivity.md")
    check_adaptivity_tables(md, os.path.join(DOCS, "adaptivity", "reduced.csv"), os.path.join(DOCS, "adaptivity", "runs.csv"),
                            "adaptivity.md")
    history = os.path.join(DOCS, "history", "adaptivity")
    check_adaptivity_tables(text("docs/history/adaptivity.md"), os.path.join(history, "first_rule_reduced.csv"),
                            os.path.join(history, "first_rule_runs.csv"), "history/adaptivity.md")
    pct = lambda r, k: [100 * float(r[k])]  # noqa: E731
    for r in read_csv(os.path.join(DOCS, "adaptivity", "answers_reduced_rough.csv")):
        check_row(text("docs/history/adaptivity.md"), r["what"], pct(r, "dem_work_ratio"), pct(r, "active_share_mean"),
                  pct(r, "l2"), pct(r, "peak"), where="answers")
    for r in read_csv(os.path.join(DOCS, "adaptivity", "similarity_cost.csv")):
        check_row(md, f"{int(r['points']):,} points, {r['strain_size']} components".replace(",", " ", 1)
                  if int(r["points"]) >= 1000 else f"{r['points']} points, {r['strain_size']} components",
                  [float(r["seconds"])], [float(r["peak_mb"])], [float(r["n2_matrix_mb"])], where="cost")
    efficiencies = ("efficiency_static", "efficiency_balanced", "efficiency_moved", "efficiency_bound")
    for r in read_csv(os.path.join(history, "first_rule_model_adaptivity-rough-1e-3.csv")):
        check_row(text("docs/history/adaptivity.md"), f"{r['rves']} on {r['workers']}",
                  *(pct(r, k) for k in efficiencies), where="scale")
    shown_rows = {("512", "2"), ("512", "80"), ("8192", "80"), ("8192", "1000")}
    for r in read_csv(os.path.join(DOCS, "scaling", "model_adaptivity-rough-1e-3.csv")):
        if (r["rves"], r["workers"]) in shown_rows:
            check_row(md, f"{r['rves']} on {r['workers']}", *(pct(r, k) for k in efficiencies),
                      [float(r["active_rves_per_worker"])], [int(r["steps_one_rve_over_fair_share"])], where="scale")
    check_phrase(md, r"leave (\d+) active a worker, and in (\d+) of the 100 steps", [3.96, 85], "scale")


def test_triaxial_fem_scale_tables_are_the_benchs_file():
    md = text("docs/triaxial.md")
    with open(os.path.join(DOCS, "triaxial", "fem_scale.json")) as f:
        d = json.load(f)
    for r in d["sizes"]:
        values = (r["gauss_points"], r["dofs"], r["residual_s"], r["tangent_s"], r["factorisation_s"], r["solve_s"],
                  r["iteration_s"], r["iteration_cpu_s"], r["factorisation_cpu_s"], r["driver_peak_rss_bytes"] / 1e6)
        for cell, value in zip(row(md, r["hexahedra"], 11), values):
            same_as_shown(cell, value, f"docs/triaxial.md FEM size {r['hexahedra']}")
    for r in d["alternatives"]:
        values = (r["setup_s"], r["solve_s"], r["cpu_s"], r["iterations"], r["relative_difference_from_lu"])
        for cell, value in zip(row(md, r["solver"], 6), values):
            same_as_shown(cell, value, f"docs/triaxial.md solver {r['solver']}")
    at = next(r for r in d["sizes"] if r["hexahedra"] == d["alternatives_at"])
    lu = (at["factorisation_s"], at["solve_s"], at["factorisation_cpu_s"] + at["solve_cpu_s"])
    for cell, value in zip(row(md, f"LU ({at['lu']})", 6), lu):
        same_as_shown(cell, value, "docs/triaxial.md solver LU")
    by = {(p["fem_time"], p["cores"]): p for p in d["projection"]}
    for cores in (16, 80, 1000):
        w, c, k = (by[(b, cores)] for b in ("wall", "processor", "processor, tangent and LU factors kept"))
        values = (w["dem_s_per_iteration"], 100 * w["fem_share"], 100 * c["fem_share"], 100 * k["fem_share"],
                  w["wall_100_steps_h"], c["wall_100_steps_h"], w["wall_100_steps_dem_only_h"], w["original_wall_h"])
        for cell, value in zip(row(md, f"{cores} cores", 9), values):
            same_as_shown(cell, value, f"docs/triaxial.md projection {cores} cores")
    m = d["model"]
    check_phrase(md, r"one 3D RVE's DEM step (\S+) ms, (\S+) DEM steps a pass, (\S+) passes a step, (\S+) Newton",
                 [1e3 * m["dem_step_s"], m["dem_steps_per_pass"], m["passes_per_step"], m["newton_iterations_per_step"]],
                 "docs/triaxial.md")
    check_phrase(md, r"FEM's share of an iteration on 1,000 cores is (\S+) %", [100 * d["fem_share_at_1000_cores"]],
                 "docs/triaxial.md")
    cell = {r["hexahedra"]: r["driver_bytes_per_cell"] / 1e3 for r in d["sizes"]}
    check_phrase(md, r"(\S+) kB per hexahedron at 12 × 12 × 24 \((\S+) kB at 8 × 8 × 16",
                 [cell["12x12x24"], cell["8x8x16"]], "docs/triaxial.md")
    assert cell["12x12x24"] == pytest.approx(d["driver_bytes_per_cell_largest"] / 1e3)
    loads = [r["load_average_1min"] for r in d["sizes"]]
    check_phrase(md, r"load average (\S+) to (\S+) as", [min(loads), max(loads)], "docs/triaxial.md")
    share = d["factorisation_share_at"]
    check_phrase(md, r"the factorisation is (\S+) % of the iteration's wall time \((\S+) % of its processor",
                 [100 * share["wall"], 100 * share["processor"]], "docs/triaxial.md")
    check_phrase(md, r"dofs to the power (\S+) from", [d["factorisation_exponent_in_dofs"]], "docs/triaxial.md")
    check_phrase(md, r"get (\S+) × faster than one core", [d["fem_speedup_for_limit_at_1000_cores"]], "docs/triaxial.md")
    check_phrase(md, r"takes (\S+) to (\S+) h with the serial FEM, against (\S+) h of DEM",
                 [by[("processor", 1000)]["wall_100_steps_h"], by[("wall", 1000)]["wall_100_steps_h"],
                  by[("wall", 1000)]["wall_100_steps_dem_only_h"]], "docs/triaxial.md")
    assert d["alternatives_largest_difference"] < 1e-8  # "every correction within 1e-8 of the LU's"
    assert d["decision"] == "distributed" and d["fem_share_at_1000_cores"] > d["model"]["serial_share_limit"]


def test_rve3d_tables_are_the_size_study_pressure_and_cost_files():
    md = text("docs/rve3d.md")
    summary = json.load(open(os.path.join(DOCS, "rve3d", "summary.json")))
    for n, s in summary["per_size"].items():
        check_row(md, n, [s["seeds"]], [s["void_ratio_0"]["mean"]], [s["coordination_0"]["mean"]],
                  [s["phi_peak_deg"]["mean"]], [s["phi_peak_deg"]["spread"]], [s["phi_cs_deg"]["mean"]],
                  [s["phi_cs_deg"]["spread"]], [100 * s["axial_strain_at_peak"]["mean"]], [s["psi_max_deg"]["mean"]],
                  where="rve3d.md")
    for r in read_csv(os.path.join(DOCS, "rve3d", "pressure.csv")):
        check_row(md, f"{float(r['pressure']) / 1e3:g} kPa", [float(r["void_ratio_0"])], [float(r["phi_peak_deg"])],
                  [100 * float(r["axial_strain_at_peak"])], [float(r["phi_cs_deg"])], [float(r["psi_max_deg"])],
                  where="rve3d.md")
    chosen, ref = summary["per_size"][str(summary["chosen_particles"])], summary["reference_2d"]
    for label, key, scale in (("e₀", "void_ratio_0", 1), ("coordination at 100 kPa", "coordination_0", 1),
                              ("φ_peak", "phi_peak_deg", 1), ("ε_axial at peak", "axial_strain_at_peak", 100),
                              ("φ at 8–10 %", "phi_cs_deg", 1), ("ψ_max", "psi_max_deg", 1)):
        check_row(md, label, [scale * chosen[key]["mean"]], [scale * ref[key]], where="rve3d.md")
    cost = json.load(open(os.path.join(DOCS, "rve3d", "cost.json")))
    check_row(md, "cost per DEM step", [1e3 * cost["seconds_per_step_2d"]], [1e3 * cost["seconds_per_step_3d"]],
              [cost["ratio_3d_2d"]], where="rve3d.md")
    assert f"**{summary['chosen_particles']} spheres**" in md


def test_geostatic_tables_are_its_files():
    md = text("docs/geostatic.md")
    s = json.load(open(os.path.join(DOCS, "geostatic", "summary.json")))
    levels = read_csv(os.path.join(DOCS, "geostatic", "levels.csv"))
    check_row(md, "K₀ of normal consolidation (the slope of σ_h against σ_v from 60 to 250 kPa)",
              [s["k0_normally_consolidated"]], where="geostatic.md")
    check(shown("from 60 to 250 kPa"), [s["k0_fit_range_pa"][0] / 1e3, s["k0_fit_range_pa"][1] / 1e3], "fit range")
    check_row(md, "σ_h/σ_v at 100 kPa (secant, from the isotropic start)", [s["k0_secant_at_100kpa"]], where="geostatic.md")
    assert (float(levels[0]["target"]), float(levels[-1]["target"])) == (3e3, 250e3)
    check_row(md, "void ratio from 3 to 250 kPa", [float(levels[0]["void_ratio"]), float(levels[-1]["void_ratio"])],
              where="geostatic.md")
    cells = row(md, "φ of this sand (drained biaxial tests of the 50, 60 and 70 kPa levels at their own σ_h)")
    check(shown(cells[0]), [s["phi_peak_deg"], s["phi_cs_deg"]], "geostatic.md φ")
    check(shown(row(md, "Jaky's K₀ = 1 − sin φ")[0]), [s["jaky"]["peak"], s["jaky"]["critical_state"]], "Jaky")
    check(shown(row(md, "measured / Jaky")[0]), [s["ratio_to_jaky"]["peak"], s["ratio_to_jaky"]["critical_state"]], "ratio")
    rule = read_csv(os.path.join(DOCS, "geostatic", "level_rule.csv"))
    labels = {"twin of all levels": "twin of all levels", "levels spaced by 2": "levels spaced by 2",
              "levels spaced by 4": "levels spaced by 4", "no level (the isotropic packing)": "no level"}
    for variant, label in labels.items():
        rows = [r for r in rule if r["variant"] == variant]
        check_row(md, label, *[[100 * float(r["q_curve_l2_vs_all_levels"])] for r in rows],
                  [float(r["consolidation_dem_steps"]) for r in rows], where="geostatic.md")


def test_footing_to_failure_table_is_its_summary():
    md = text("docs/footing.md")
    s = json.load(open(os.path.join(DOCS, "footing", "summary.json")))["surcharge_nq"]
    rows = read_csv(os.path.join(DOCS, "footing", "nq", "load_settlement.csv"))
    assert s["levelled_off"] and s["resumes"] == 0
    check_row(md, "levelled off at", [100 * s["final_load"], s["steps"], s["ultimate"] / 1e3, 1, 100 * s["rise_last_1pc"]],
              where="footing.md")
    check_row(md, "Prandtl q N_q, φ_peak = 30.1°", [s["closed_form"] / 1e3, s["ratio"]], where="footing.md")
    check_row(md, "Prandtl q N_q, φ_cs = 18.3°", [s["closed_form_critical_state"] / 1e3, s["ratio_critical_state"]],
              where="footing.md")
    assert (round(s["phi_peak_deg"], 1), round(s["phi_cs_deg"], 1)) == (30.1, 18.3)
    check_row(md, "the φ whose q N_q is q_ult", [s["phi_mobilised_deg"]], where="footing.md")
    check_row(md, "after the plateau", [s["q_max"] / 1e3, 100 * s["q_max_load"]], where="footing.md")
    check_row(md, "run to the plateau", [s["steps"], s["newton_iterations"], s["carried_steps"],
                                         s["wall_time_s"] / 60, 2], where="footing.md")
    check_phrase(md, r"It crosses (\d+) elements along its length", [s["band_cells"]], "footing.md")
    check_phrase(md, r"x = (\S+)–(\S+) B and down to (\S+) B", [*s["band_x_range"], s["band_deepest"]], "footing.md")
    check_phrase(md, r"past that point, to (\S+) % of B", [100 * s["run_on_to"]], "footing.md")
    at = {round(float(r["settlement_ratio"]), 4): float(r["bearing_pressure_kpa"]) for r in rows}
    check_phrase(md, r"the fine one gives (\d+) kPa there", [at[0.056]], "footing.md")


WALL_LABELS = {"active_smooth": "active, smooth", "active_rough": "active, rough", "passive_smooth": "passive, smooth",
               "passive_rough": "passive, rough", "rotation_smooth": "rotated about its toe, smooth"}


def test_wall_tables_are_its_summary():
    md = text("docs/wall.md")
    summary = json.load(open(os.path.join(DOCS, "wall", "summary.json")))
    assert set(summary) == set(WALL_LABELS)
    for name, r in summary.items():
        label = WALL_LABELS[name]
        assert r["resumes"] == 0
        check_row(md, label, [r["k_first_step"]], [r["ultimate"]], [100 * r["ultimate_movement_over_h"]],
                  [r["closed_form"], r["ratio"]], [r["closed_form_critical_state"], r["ratio_critical_state"]],
                  [r["wall_friction_deg"]], [r["k_from_wall_stresses"]], where="wall.md", width=8)
        assert r["closed_form_name"] in row(md, label, 8)[3]
        w, (lo, hi) = r["wedge_closed_form_deg"], r["textbook_movement_over_h"]
        check_row(md, label, [100 * r["mobilised_movement_over_h"]], [100 * lo, 100 * hi], [r["wedge_angle_deg"]],
                  [r["wedge_edge_deg"]], [w["peak"]], [w["roscoe"]], [w["arthur"]], [r["resultant_height_over_h"]],
                  [r["resultant_height_closed_form_over_h"]], where="wall.md", width=10)
        check_row(md, label, [r["steps"]], [r["newton_iterations"]], [r["carried_steps"]], [r["wall_time_s"] / 60],
                  [r["consolidation_seconds"], r["consolidation_rounds"]], [100 * r["start_residual_relative"]],
                  where="wall.md", width=7)


def test_self_weight_footing_table_is_its_summary():
    """docs/footing_self_weight.md: the self-weight footing's numbers from its summary, the closed forms
    recomputed by the method of characteristics, the ultimate pressure from the committed curve."""
    from multiscale import bearing
    md = text("docs/footing_self_weight.md")
    s = json.load(open(os.path.join(DOCS, "footing", "summary.json")))["self_weight_ngamma"]
    rows = read_csv(os.path.join(DOCS, "footing", "ngamma", "load_settlement.csv"))
    assert s["resumes"] == 0
    scale = 0.5 * s["unit_weight"] * s["width"]
    for key, phi in (("closed_form", s["phi_peak_deg"]), ("closed_form_critical_state", s["phi_cs_deg"]),
                     ("closed_form_at_band_stress", s["phi_peak_at_band_stress_deg"])):
        assert s[key] == pytest.approx(scale * bearing.ngamma_smooth(phi), rel=1e-9)
    settle = np.array([float(r["settlement_ratio"]) for r in rows])
    q = np.array([float(r["bearing_pressure_kpa"]) for r in rows])
    end = int(np.argmin(np.abs(settle - s["final_load"]))) + 1
    last = settle[:end] >= settle[end - 1] - 0.01 * (1 + 1e-9)
    assert s["ultimate"] / 1e3 == pytest.approx(np.mean(q[:end][last]), rel=1e-5)
    check_row(md, "where it stopped rising", [100 * s["final_load"], s["steps"], s["ultimate"] / 1e3, 1,
                                              100 * s["rise_last_1pc"]], where="footing.md")
    check_row(md, f"0.5 γ B N_γ, φ_peak = {s['phi_peak_deg']:.1f}°", [s["closed_form"] / 1e3, s["ratio"]],
              where="footing.md")
    check_row(md, f"0.5 γ B N_γ, φ_cs = {s['phi_cs_deg']:.1f}°",
              [s["closed_form_critical_state"] / 1e3, s["ratio_critical_state"]], where="footing.md")
    check_row(md, "the φ whose 0.5 γ B N_γ is q_ult", [s["phi_mobilised_deg"]], where="footing.md")
    check_row(md, "at the shear zone's stress", [s["band_sigma3"] / 1e3, s["phi_peak_at_band_stress_deg"],
                                                 s["closed_form_at_band_stress"] / 1e3, s["ratio_at_band_stress"]],
              where="footing.md")
    check_row(md, "self-weight run", [s["steps"], s["newton_iterations"], s["carried_steps"], s["wall_time_s"] / 60, 2],
              where="footing.md")
    for p in s["sand_by_level"]:
        check_row(md, f"{p['sigma_v_pa'] / 1e3:.0f} kPa level", [p["sigma_h_pa"] / 1e3], [p["phi_peak_deg"]],
                  [p["phi_cs_deg"]], where="footing.md")
    check_phrase(md, r"up to (\d+) at once \(step (\d+)\), (\d+) at the end",
                 [s["loose_points_max"], s["loose_points_max_step"], s["loose_points_at_plateau"]], "footing.md")
    check_phrase(md, r"the footing settles (\S+) m, a quarter of the depth of the slip-line field \((\S+) m at φ_peak\)",
                 [s["embedment_m"], s["slip_line_depth_m"]["peak"]], "footing.md")
    check_phrase(md, r"the slip-line field, (\S+)–(\S+) m \(white", [s["slip_line_depth_m"]["peak"],
                                                                     s["slip_line_depth_m"]["mobilised"]], "footing.md")
    check_phrase(md, r"The zone crosses (\d+) elements", [s["band_cells"]], "footing.md")
    check_phrase(md, r"x = (\S+)–(\S+) B and down to (\S+) B\); its depth",
                 [*(v / s["width"] for v in s["band_x_range"]), s["band_deepest"] / s["width"]], "footing.md")
    first = float(read_csv(os.path.join(DOCS, "geostatic", "levels.csv"))[0]["sigma_v"])
    check_phrase(md, r"σ_v (\S+) against (\S+) Pa at the 3 kPa", [s["level_set_first_sigma_v"], first], "footing.md")
    checks = read_csv(os.path.join(DOCS, "footing", "ngamma", "closed_form.csv"))
    check_phrase(md, r"N_q to (\S+)·10⁻⁵, (\S+)·10⁻⁴ and (\S+)·10⁻⁴ at φ = 20°, 30° and 40°",
                 [abs(float(c["n_q_error"])) / e for c, e in zip(checks, (1e-5, 1e-4, 1e-4))], "footing.md")
    check_phrase(md, r"moves N_γ by at most (\S+)·10⁻⁵", [max(abs(float(c["n_gamma_change"])) for c in checks) / 1e-5],
                 "footing.md")
    check_phrase(md, r"N_γ = (\S+), (\S+) and (\S+) at 20°, 30° and 40°", [float(c["n_gamma"]) for c in checks],
                 "footing.md")
    assert [float(c["n_gamma"]) for c in checks] == pytest.approx([bearing.ngamma_smooth(float(c["phi_deg"]))
                                                                   for c in checks], rel=1e-5)
    peaks = [p["phi_peak_deg"] for p in s["sand_by_level"]]
    lateral = [p["sigma_h_pa"] / 1e3 for p in s["sand_by_level"]]
    check_phrase(md, r"give φ_peak (\S+)–(\S+)° from (\d+) to (\d+) kPa", [min(peaks), max(peaks), min(lateral), max(lateral)],
                 "footing.md")


def test_3d_rate_table_is_its_csv():
    md = text("docs/triaxial_rves.md")
    rows = {r["k"]: r for r in read_csv(os.path.join(DOCS, "triaxial", "rate.csv"))}
    rule = json.load(open(os.path.join(DOCS, "triaxial", "rate.json")))
    label = {"50000": "5·10⁴", "100000": "10⁵", "250000": "2.5·10⁵", "500000": "5·10⁵", "1e+06": "10⁶"}
    for k, name in label.items():
        r = rows[k]
        twin = next(t for t in rows.values() if t["twin_of"] == k)
        vals = [[float(r[c])] for c in ("to_slowest_rms_deg",)] + [[float(twin["to_slowest_rms_deg"])]]
        vals += [[float(r[c])] for c in ("to_twin_rms_deg", "dem_steps_per_step", "passes_per_step", "to_element_rms_deg")]
        cells = row(md, name, 7)
        check(shown(cells[0]), vals[0], f"triaxial.md {name}")
        for i, v in enumerate(vals[1:], start=1):
            check(shown(cells[i]), v, f"triaxial.md {name} column {i + 1}")
    assert rule["chosen_k"] == 1e5
    check_phrase(md, r"the mean distance between twins, is (\S+)° RMS", [rule["chaos_rms_deg"]], "triaxial.md")
    check_phrase(md, r"within 1.5 × the chaos \((\S+)°\)", [rule["limit_rms_deg"]], "triaxial.md")


def test_reduced_3d_run_table_is_its_summary():
    md = text("docs/triaxial_rves.md")
    s = json.load(open(os.path.join(DOCS, "triaxial", "summary.json")))
    curve = columns(os.path.join(DOCS, "triaxial", "curve.csv"))
    assert s["resumes"] == 0 and s["rves"] == 128 and s["spheres_per_rve"] == 1000
    k = int(np.argmax(curve["phi_deg"]))
    assert s["phi_peak_deg"] == pytest.approx(curve["phi_deg"][k], abs=1e-4)
    assert s["peak_axial_stress"] / 1e3 == pytest.approx(curve["axial_stress_kpa"][k], rel=1e-5)
    check_row(md, "reached", [100 * s["final_axial_strain"], s["steps"]], where="triaxial.md")
    check_row(md, "peak", [s["peak_axial_stress"] / 1e3, 100 * s["axial_strain_at_peak"], s["phi_peak_deg"]],
              where="triaxial.md")
    check_row(md, "at 10 %", [s["axial_stress_at_10pc"] / 1e3, s["phi_at_end_deg"], 100 * s["volumetric_strain_at_end"]],
              where="triaxial.md")
    check_row(md, "to 2 % axial strain, against the element test",
              [s["pre_peak_to_element_rms_deg"], s["pre_peak_to_element_max_deg"], s["element_phi_peak_deg"]],
              where="triaxial.md")
    check_row(md, "cost", [s["passes_per_step"], s["newton_iterations"], s["newton_iterations_mean"], s["carried_steps"],
                           s["cutbacks"], s["wall_time_s"] / 60, 2], where="triaxial.md")
    check_row(md, "residual", [s["residual_median"], s["residual_max"], 100 * s["start_residual_relative"]],
              where="triaxial.md")
    loc = s["localisation"]
    check_row(md, "localisation", [loc["points"], *(1e3 * v for v in loc["spreads_m"]), 100 * s["strain_share_middle_half"],
                                   s["points_middle_half"]], where="triaxial.md")
    check_phrase(md, r"mean lateral stress is (\d+) kPa at the end", [s["mean_lateral_stress_at_end"] / 1e3], "triaxial.md")
    check_phrase(md, r"its longest spread (\d+)° from the vertical and its centroid at (\S+) of the height",
                 [loc["longest_from_vertical_deg"], loc["centroid_z_over_h"]], "triaxial.md")
    check_phrase(md, r"From step (\d+) on, points lose their confinement \(loose points, \[loose.md\]\(loose.md\)\): up to "
                 r"(\d+) at once, (\d+) at the end. Of those \d+, (\d+) lie in the middle half of the height and (\d+)",
                 [s["loose_first_step"], s["loose_points_max"], s["loose_points_at_end"], s["loose_at_end_in_middle_half"],
                  s["loose_at_end_in_outer_half"]], "triaxial.md")
    p = s["projection"]
    check_phrase(md, r"The workers spent (\S+) s per RVE and step", [p["worker_seconds_per_rve_step"]], "triaxial.md")
    check_phrase(md, r"this run's (\S+) iterations", [p["newton_iterations_per_step"]], "triaxial.md")
    for label, cells in (("1,024 RVEs (4 × 4 × 8) on 2 cores", "1024 RVEs on 2 cores"), ("8,192 RVEs on 16 cores", None),
                         ("8,192 RVEs on 80 cores", None), ("8,192 RVEs on 1,000 cores", None)):
        key = cells or label.replace(",", "")
        check_row(md, label, [p["hours_100_steps"][key]], where="triaxial.md")
    check_phrase(md, r"met: (\S+) h of the (\S+) is the serial FEM", [p["serial_fem_hours_8192"],
                                                                      p["hours_100_steps"]["8192 RVEs on 80 cores"]],
                 "triaxial.md")


def test_memory_paragraph_is_the_benchs_fits():
    """docs/triaxial.md: the workers' and RVEs' memory from bench/memory.py's fits, and the
    original's case estimated from them as run.check_memory does."""
    from multiscale import run
    md = text("docs/triaxial.md")
    with open(os.path.join(DOCS, "scaling", "memory.json")) as f:
        fits = json.load(f)["fits"]
    check_phrase(md, r"Per RVE worker it takes (\S+) MB and per Gauss point (\S+) × the packing file",
                 [run.WORKER_BYTES / 1e6, run.RVE_FILE_FACTOR], "docs/triaxial.md")
    per_worker = [r["per_worker_bytes"] / 1e6 for r in fits]
    factor = [r["per_rve_over_file"] for r in fits]
    check_phrase(md, r"gives (\S+)–(\S+) MB a worker and (\S+)–(\S+) × the file an RVE",
                 [min(per_worker), max(per_worker), min(factor), max(factor)], "docs/triaxial.md")
    by = {r["packing"]: r for r in fits if r["trial_mode"] == "continue"}
    check_phrase(md, r"\((\S+) MB for `rve/rve3d_1000.yade.bin`, (\S+) MB for a 400-disk",
                 [by["rve/rve3d_1000.yade.bin"]["per_rve_bytes"] / 1e6, by["rve/rve_400_p2k.yade.bin"]["per_rve_bytes"] / 1e6],
                 "docs/triaxial.md")
    file_3d = by["rve/rve3d_1000.yade.bin"]["file_bytes"]
    rves = 8192 * run.RVE_FILE_FACTOR * file_3d
    total = run.BASE_BYTES + 1024 * run.CELL_BYTES[3] + 2 * run.WORKER_BYTES + rves
    check_phrase(md, r"two workers a node that is (\S+) GB \(the RVEs (\S+) GB\)", [total / 1e9, rves / 1e9],
                 "docs/triaxial.md")


def test_rough_self_weight_footing_is_its_summary():
    """docs/footing_self_weight.md, the rough footing: its numbers from its summary, the bounds
    recomputed (the smooth exact value, the mechanism's upper bound), the ultimate pressure and the
    comparison with the smooth footing from the committed curves."""
    from multiscale import bearing
    md = text("docs/footing_self_weight.md")
    table = json.load(open(os.path.join(DOCS, "footing", "summary.json")))
    s, smooth = table["self_weight_ngamma_rough"], table["self_weight_ngamma"]
    assert s["resumes"] == 0 and s["interface"] == "rough"
    scale = 0.5 * s["unit_weight"] * s["width"]
    assert s["closed_form"] == pytest.approx(scale * bearing.ngamma_smooth(s["phi_peak_deg"]), rel=1e-9)
    assert s["upper_bound"] == pytest.approx(scale * bearing.ngamma_rough_upper(s["phi_peak_deg"]), rel=1e-6)
    assert s["closed_form"] < s["ultimate"] < s["upper_bound"]
    curve = {}
    for name in ("ngamma", "ngamma_rough"):
        rows = read_csv(os.path.join(DOCS, "footing", name, "load_settlement.csv"))
        curve[name] = np.array([[float(r["settlement_ratio"]), float(r["bearing_pressure_kpa"])] for r in rows]).T
    settle, q = curve["ngamma_rough"]
    end = int(np.argmin(np.abs(settle - s["final_load"]))) + 1
    last = settle[:end] >= settle[end - 1] - 0.01 * (1 + 1e-9)
    assert s["ultimate"] / 1e3 == pytest.approx(np.mean(q[:end][last]), rel=1e-5)
    check_row(md, "rough: where it stopped rising", [100 * s["final_load"], s["steps"], s["ultimate"] / 1e3,
                                                     100 * s["rise_last_1pc"], 1], where="footing_self_weight.md")
    check_row(md, f"rough: the bounds, φ_peak = {s['phi_peak_deg']:.1f}°",
              [s["ratio"], s["closed_form"] / 1e3, s["ratio_upper_bound"], s["upper_bound"] / 1e3],
              where="footing_self_weight.md")
    check_row(md, f"rough: the bounds, φ_cs = {s['phi_cs_deg']:.1f}°",
              [s["ratio_critical_state"], s["closed_form_critical_state"] / 1e3, s["ratio_upper_bound_critical_state"],
               s["upper_bound_critical_state"] / 1e3], where="footing_self_weight.md")
    check_row(md, "rough: the φ that gives q_ult", [s["phi_mobilised_upper_bound_deg"], s["phi_mobilised_deg"]],
              where="footing_self_weight.md")
    check_row(md, "rough: against the smooth footing", [s["ultimate"] / smooth["ultimate"], smooth["ultimate"] / 1e3,
                                                        s["horizontal_over_vertical"]], where="footing_self_weight.md")
    check_row(md, "rough: at the shear zone's stress", [s["band_sigma3"] / 1e3, s["phi_peak_at_band_stress_deg"],
                                                        s["closed_form_at_band_stress"] / 1e3, s["ratio_at_band_stress"]],
              where="footing_self_weight.md")
    check_row(md, "rough: embedded by its settlement", [s["embedment_m"], s["closed_form_embedded"] / 1e3,
                                                        s["ratio_embedded"]], where="footing_self_weight.md")
    check_row(md, "rough: the run", [s["steps"], s["newton_iterations"], s["carried_steps"], s["wall_time_s"] / 60, 2],
              where="footing_self_weight.md")
    s0, q0 = curve["ngamma"]
    upto = s0 <= 0.08 + 1e-9
    gap = np.abs(np.interp(s0[upto], settle, q) / q0[upto] - 1).max()
    check_phrase(md, r"The run carried (\d+) % more than the smooth footing\. The two curves lie within (\d+) % of "
                     r"each other up to (\d+) % of B", [100 * (s["ultimate"] / smooth["ultimate"] - 1), 100 * gap, 8],
                 "footing_self_weight.md")
    check_phrase(md, r"up to the bound, (\S+) × the smooth value at φ_peak", [s["upper_bound"] / s["closed_form"]],
                 "footing_self_weight.md")
    check_phrase(md, r"bracket gives (\S+)–(\S+)°, around the element tests' (\S+)°",
                 [s["phi_mobilised_upper_bound_deg"], s["phi_mobilised_deg"], s["phi_peak_deg"]], "footing_self_weight.md")
    check_phrase(md, r"in a zone of (\d+) elements \(x = (\S+)–(\S+) B, down to (\S+) B\), nearer the edge than the "
                     r"smooth footing's \((\S+)–(\S+) B\)",
                 [s["band_cells"], *(v / s["width"] for v in s["band_x_range"]), s["band_deepest"] / s["width"],
                  *(v / smooth["width"] for v in smooth["band_x_range"])], "footing_self_weight.md")
    m = s["upper_bound_mechanism"]
    check_phrase(md, r"a wedge of (\S+)° whose apex is (\S+) m deep, and a zone down to (\S+) m that reaches the "
                     r"surface (\S+) m from", [m["wedge_deg"], m["apex_depth_m"], m["depth_m"], m["reach_m"]],
                 "footing_self_weight.md")
    check_phrase(md, r"loose points: (\d+) at the end \(step (\d+)\)", [s["loose_points_at_plateau"], s["steps"]],
                 "footing_self_weight.md")
    checks = read_csv(os.path.join(DOCS, "footing", "ngamma_rough", "closed_form.csv"))
    check_phrase(md, r"Prandtl's N_q to (\S+)·10⁻⁶, (\S+)·10⁻⁵ and (\S+)·10⁻⁵ at 20°, 30°",
                 [abs(float(c["n_q_error"])) / e for c, e in zip(checks, (1e-6, 1e-5, 1e-5))], "footing_self_weight.md")
    check_phrase(md, r"twice the slices move N_γ by at most (\S+)·10⁻⁵",
                 [max(abs(float(c["n_gamma_change"])) for c in checks) / 1e-5], "footing_self_weight.md")
    check_phrase(md, r"the bound is N_γ = (\S+), (\S+) and (\S+) at 20°, 30° and 40° \(the smooth exact values: (\S+), "
                     r"(\S+) and (\S+)\)", [float(c["n_gamma_upper_bound"]) for c in checks] +
                 [float(c["n_gamma_smooth"]) for c in checks], "footing_self_weight.md")
    check_phrase(md, r"a factor of (\S+) at 30°", [float(checks[1]["n_gamma_upper_bound"]) / float(checks[1]["n_gamma_smooth"])],
                 "footing_self_weight.md")
    assert [float(c["n_gamma_upper_bound"]) for c in checks] == pytest.approx(
        [bearing.ngamma_rough_upper(float(c["phi_deg"])) for c in checks], rel=1e-5)


def test_3d_similarity_row_of_the_first_rule_is_its_csv():
    md = text("docs/history/adaptivity.md")
    history = os.path.join(DOCS, "history", "adaptivity")
    r = read_csv(os.path.join(history, "first_rule_triaxial.csv"))[0]
    check_row(md, f"triaxial {r['tolerance']}", *([100 * float(r[k])] for k in ("dem_work_ratio", "active_share_mean",
                                                                               "active_share_last")),
              [float(r["transfers"])], *([100 * float(r[k])] for k in ("l2", "peak", "stress_at_10pc")),
              where="adaptivity.md")
    share = columns(os.path.join(history, "first_rule_triaxial-3e-4", "active_share.csv"))["active_share"]
    alone = int(np.argmax(share > 1.5 / 128))  # steps in which one RVE answered for all
    assert (share[:alone] == share[0]).all() and share[0] == pytest.approx(1 / 128, abs=1e-4)
    check_phrase(md, r"one RVE answered for all in the first (\d+) steps", [alone], "adaptivity.md")
    check_phrase(md, r"after step (\d+), (\S+) % of the points were active again", [alone + 1, 100 * share[alone]],
                 "adaptivity.md")
    sim, ref = (columns(os.path.join(d, "triaxial.csv")) for d in (os.path.join(history, "first_rule_triaxial-3e-4"),
                                                                   os.path.join(DOCS, "adaptivity", "triaxial-0")))
    low = int(np.argmin(-sim["axial_stress"][:10]))
    check_phrase(md, r"jumped to (\d+) kPa at (\S+) % \(tolerance 0: (\d+) kPa\) and fell to (\d+) kPa at (\S+) %",
                 [-sim["axial_stress"][1] / 1e3, 100 * sim["axial_strain"][1], -ref["axial_stress"][1] / 1e3,
                  -sim["axial_stress"][low] / 1e3, 100 * sim["axial_strain"][low]], "adaptivity.md")
    assert -sim["axial_stress"][1] == pytest.approx((-sim["axial_stress"]).max())  # the jump is its peak


def test_8192_startup_section_is_its_json():
    md = text("docs/triaxial_rves.md")
    d = json.load(open(os.path.join(DOCS, "triaxial", "startup_8192.json")))
    assert d["resumed_record_is_the_whole_one"] and d["hosts"] == ["hostA", "hostB"]
    assert all("8192 RVEs on 2 workers over 2 MPI ranks" in line for line in d["pool"])
    check_phrase(md, r"It runs:\*\* (\d+) s in all, the steps (\d+) s and (\d+) s",
                 [d["whole_wall_s"], *d["step_wall_s"]], "triaxial_rves.md")
    check_phrase(md, r"It checkpoints:\*\* (\S+) GB a checkpoint", [d["checkpoint_bytes"] / 1e9], "triaxial_rves.md")
    check_phrase(md, r"killed \(SIGKILL\) (\d+) s in", [d["killed_after_s"]], "triaxial_rves.md")
    check_phrase(md, r"took it to the end in (\d+) s", [d["resumed_wall_s"]], "triaxial_rves.md")
    check_phrase(md, r"Two runs of (\d+) steps", [d["steps"]], "triaxial_rves.md")


def test_first_rule_footing_story_is_its_files():
    md = text("docs/history/adaptivity.md")
    history = os.path.join(DOCS, "history", "adaptivity")
    run = columns(os.path.join(history, "first_rule_footing_to_2.8pc.csv"))
    ref = columns(os.path.join(DOCS, "footing", "nq", "load_settlement.csv"))
    sim = read_csv(os.path.join(history, "first_rule_footing_similarity.csv"))
    check_phrase(md, r"one RVE answered for all (\d+) points in the first step, and the bearing pressure came out (\d+) "
                     r"kPa against tolerance 0's (\d+) kPa",
                 [json.load(open(os.path.join(DOCS, "footing", "nq", "footing_summary.json")))["dem_work_split"]["points"],
                  run["bearing_pressure"][0] / 1e3,
                  ref["bearing_pressure_kpa"][0]], "history/adaptivity.md")
    assert run["dem_steps_total"][0] < 100 and int(sim[0]["active"]) == int(sim[0]["reactivated"]) + 1  # one RVE stepped
    check_phrase(md, r"Then (\d+) points were reactivated at once", [int(sim[0]["reactivated"])], "history/adaptivity.md")
    check_phrase(md, r"the pressure fell to (\d+) kPa at (\S+) % \(tolerance 0: (\d+) kPa\); reactivations went on at "
                     r"(\d+), (\d+), (\d+) and (\d+) points", [run["bearing_pressure"][1] / 1e3, 100 * run["settlement_ratio"][1],
                                                            ref["bearing_pressure_kpa"][1]] +
                 [int(r["reactivated"]) for r in sim[1:5]], "history/adaptivity.md")
    check_phrase(md, r"stopped at (\S+) % of B", [100 * run["settlement_ratio"][-1]], "history/adaptivity.md")


def test_footing_similarity_table_is_its_csv():
    md = text("docs/adaptivity.md")
    label = {"0": "footing 0 (committed)", "twin": "footing twin (k + 1 %)"}
    rows = read_csv(os.path.join(DOCS, "adaptivity", "footing.csv"))
    assert rows[0]["tolerance"] == "0" and len(rows) >= 3
    for r in rows:
        pct = lambda k: [100 * float(r[k])]  # noqa: E731
        check_row(md, label.get(r["tolerance"], f"footing {r['tolerance']}"), pct("dem_work_ratio"), [float(r["wall_s"])],
                  pct("active_share_mean"), pct("active_share_last"), [int(r["transfers"])], pct("final_load"),
                  [float(r["ultimate_kpa"])], pct("ultimate"), pct("l2"), [int(r["band_cells"])], pct("dem_over_coarse"),
                  where="adaptivity.md footing")
    summary = json.load(open(os.path.join(DOCS, "footing", "summary.json")))["surcharge_nq"]
    assert float(rows[0]["ultimate_kpa"]) == pytest.approx(summary["ultimate"] / 1e3, abs=0.05)
    check_phrase(md, r"DEM steps to (\S+) % \(of tolerance 0's\)", [100 * summary["final_load"]], "adaptivity.md footing")


def test_footing_similarity_story_is_its_files():
    md = text("docs/adaptivity.md")
    runs = {t: columns(os.path.join(DOCS, "adaptivity", f"footing-{t}", "footing.csv")) for t in ("3e-4", "twin")}
    shares = json.load(open(os.path.join(DOCS, "adaptivity", "footing-3e-4", "footing.json")))["active_share"]
    ref = columns(os.path.join(DOCS, "footing", "nq", "load_settlement.csv"))
    rows = {r["tolerance"]: r for r in read_csv(os.path.join(DOCS, "adaptivity", "footing.csv"))}
    coarse = next(r for r in read_csv(os.path.join(DOCS, "footing", "timing.csv")) if r["run"].startswith("runs/footing (c"))
    coarse_dem = float(coarse["dem_steps_accepted_steps"])
    with open(os.path.join(ROOT, "cases", "footing.toml"), "rb") as f:
        loading = tomllib.load(f)["loading"]
    n = round(loading["target"] / loading["increment"])  # the coarse footing's steps
    assert shares[0] == 1.0 and runs["3e-4"]["bearing_pressure"][0] == pytest.approx(1e3 * ref["bearing_pressure_kpa"][0], rel=1e-5)
    check_phrase(md, r"every point active: (\S+) kPa in both. Then (\S+) % of the points stayed active",
                 [ref["bearing_pressure_kpa"][0], 100 * shares[1]], "adaptivity.md footing")
    check_phrase(md, r"to (\S+) % at the end. Over the (\d+) steps tolerance 0 ran, the run took (\S+) % of its DEM steps, and "
                     r"its curve lay (\S+) % \(L2\) from it where the twin's lay (\S+) %: (\S+) × the spread",
                 [100 * shares[-1], int(rows["0"]["steps"]), 100 * float(rows["3e-4"]["dem_work_ratio"]),
                  100 * float(rows["3e-4"]["l2"]), 100 * float(rows["twin"]["l2"]),
                  float(rows["3e-4"]["l2"]) / float(rows["twin"]["l2"])], "adaptivity.md footing")
    check_phrase(md, r"levelled off at (\S+) % of B \(tolerance 0: (\S+) %, the twin: (\S+) %\), (\S+) % higher, with a shear "
                     r"zone of (\d+) cells against (\d+)", [100 * float(rows[t]["final_load"]) for t in ("3e-4", "0", "twin")] +
                 [100 * float(rows["3e-4"]["ultimate"]), int(rows["3e-4"]["band_cells"]), int(rows["0"]["band_cells"])],
                 "adaptivity.md footing")
    lo, hi = 22, 36  # steps 23-36: both runs alone on the machine
    wall = {t: runs[t]["wall_time_s"][lo:hi].sum() for t in runs}
    dem = {t: runs[t]["dem_steps_total"][lo:hi].sum() for t in runs}
    check_phrase(md, r"over steps (\d+)–(\d+), which both ran with the machine to themselves, the run at 3·10⁻⁴ took (\d+) s and "
                     r"the twin (\d+) s \((\d+) %\), for (\d+) % of the DEM steps",
                 [lo + 1, hi, wall["3e-4"], wall["twin"], 100 * wall["3e-4"] / wall["twin"], 100 * dem["3e-4"] / dem["twin"]],
                 "adaptivity.md footing")
    runs["1e-3"] = columns(os.path.join(DOCS, "adaptivity", "footing-1e-3", "footing.csv"))
    check_phrase(md, r"To the coarse footing's (\S+) % of B \((\d+) steps\), the refined one took (\d+) % of the coarse footing's DEM "
                     r"steps at 3·10⁻⁴, (\d+) % at 10⁻³ \(tolerance 0: (\d+) %\); to where it levelled off, (\d+) % and (\d+) %",
                 [100 * loading["target"], n, 100 * runs["3e-4"]["dem_steps_total"][:n].sum() / coarse_dem,
                  100 * runs["1e-3"]["dem_steps_total"][:n].sum() / coarse_dem, 100 * ref["dem_steps"][:n].sum() / coarse_dem,
                  100 * float(rows["3e-4"]["dem_over_coarse"]), 100 * float(rows["1e-3"]["dem_over_coarse"])],
                 "adaptivity.md footing")
    wide = json.load(open(os.path.join(DOCS, "adaptivity", "footing-1e-3", "footing.json")))["active_share"]
    check_phrase(md, r"At 10⁻³ the far field tied in larger groups: (\S+) % of the points active after the first step, (\S+) % at the "
                     r"end, (\S+) % of the DEM steps; but the curve lay (\S+) × the spread from tolerance 0's and the ultimate pressure "
                     r"(\S+) % above it",
                 [100 * wide[1], 100 * wide[-1], 100 * float(rows["1e-3"]["dem_work_ratio"]),
                  float(rows["1e-3"]["l2"]) / float(rows["twin"]["l2"]), 100 * float(rows["1e-3"]["ultimate"])],
                 "adaptivity.md footing")


def test_adaptivity_findings_are_its_files():
    md = text("docs/adaptivity.md")
    runs = {(r["case"], r["tolerance"]): r for r in read_csv(os.path.join(DOCS, "adaptivity", "runs.csv"))}
    reduced = {(r["case"], r["tolerance"]): r for r in read_csv(os.path.join(DOCS, "adaptivity", "reduced.csv"))}
    first = {(r["case"], r["tolerance"]): r for r in read_csv(os.path.join(DOCS, "history", "adaptivity", "first_rule_runs.csv"))}
    share = {k: columns(os.path.join(DOCS, "adaptivity", f"{k[0]}-{k[1]}", "active_share.csv"))["active_share"] for k in runs}
    rough = runs[("rough", "3e-4")]
    check_phrase(md, r"saves a fifth of the DEM work.\*\* (\S+) % of the DEM steps at (\S+) × the spread, its peak and stress at 10 % "
                     r"within (\S+) % and (\S+) %", [100 * float(rough["dem_work_ratio"]), float(rough["l2_over_spread"]),
                                                    abs(100 * float(rough["peak"])), abs(100 * float(rough["stress_at_10pc"]))], "adaptivity.md")
    paper = columns(os.path.join(PAPER, "rough", "platen.csv"))["wall_time_s"].sum()
    check_phrase(md, r"Its steps took (\d+) s where `make paper`'s rough run's took (\d+) s \((\d+) %\)",
                 [float(rough["wall_s"]), paper, 100 * float(rough["wall_s"]) / paper], "adaptivity.md")
    r = share[("rough", "3e-4")]
    rise, full = int(np.argmax(r[1:20])) + 1, int(np.argmax(r[1:] == 1.0)) + 1  # the band forms; all active again
    check_phrase(md, r"After the first step (\S+) % of the points were active .* the share rose to (\S+) % by step (\d+) as the band "
                     r"formed, fell to (\S+) % as the points outside it unloaded alike, and was (\S+)–100 % from step (\d+) \((\S+) %\) on",
                 [100 * r[1], 100 * r[rise], rise + 1, 100 * r[rise:full].min(), 100 * r[full:].min(), full + 1, 0.1 * (full + 1)],
                 "adaptivity.md")
    alone = {t: next(i for i in range(1, 100) if share[("smooth", t)][i] > 2.5 / 512) for t in ("3e-4", "1e-3")}
    check_phrase(md, r"at 3·10⁻⁴ to step (\d+) \((\S+) %\), at 10⁻³ to step (\d+), past the peak",
                 [alone["3e-4"], 0.1 * alone["3e-4"], alone["1e-3"]], "adaptivity.md")
    check_phrase(md, r"\(at 3·10⁻⁴, (\S+) % of the points active by step (\d+)\): (\S+) × the spread at 3·10⁻⁴ \(the band at (\d+)° "
                     r"as `make paper`'s\), (\S+) × at 10⁻³ with two bands at (\d+)° and (\d+)° where `make paper` has one at (\d+)°",
                 [100 * share[("smooth", "3e-4")][28], 29, float(runs[("smooth", "3e-4")]["l2_over_spread"]),
                  float(runs[("smooth", "3e-4")]["inclinations_deg"].split()[0]), float(runs[("smooth", "1e-3")]["l2_over_spread"])] +
                 [float(x) for x in runs[("smooth", "1e-3")]["inclinations_deg"].replace("vs", "").split()], "adaptivity.md")
    big = [reduced[("smooth", t)] for t in ("1e-3", "3e-3", "1e-2")]
    assert all(float(b["active_share_last"]) == pytest.approx(1 / 32, abs=1e-4) for b in big)
    check_phrase(md, r"at 10⁻³ and above, (\S+)–(\S+) % of the DEM steps, (\S+)–(\S+) × the spread",
                 [100 * min(float(b["dem_work_ratio"]) for b in big), 100 * max(float(b["dem_work_ratio"]) for b in big),
                  min(float(b["l2_over_spread"]) for b in big), max(float(b["l2_over_spread"]) for b in big)], "adaptivity.md")
    last = [float(runs[k]["active_share_last"]) for k in (("smooth", "3e-4"), ("rough", "3e-4"), ("smooth", "1e-3"))]
    check_phrase(md, r"(\S+)–(\S+) % of the points were active at the end of each paper-size run", [100 * min(last), 100 * max(last)],
                 "adaptivity.md")
    r1 = runs[("rough", "1e-3")]
    s1 = share[("rough", "1e-3")]
    tied_from = next(i for i in range(20, 100) if (s1[i:] < 0.51).all())
    check_phrase(md, r"At 10⁻³ the rough case ran (\S+) % of the DEM steps at (\S+) × the spread, its peak and stress at 10 % within "
                     r"(\S+) % and (\S+) %, both bands in place, its steps in (\d+) s \((\d+) % of `make paper`'s\): half its points, "
                     r"those outside the bands, stayed tied from step (\d+) to the end",
                 [100 * float(r1["dem_work_ratio"]), float(r1["l2_over_spread"]), abs(100 * float(r1["peak"])),
                  abs(100 * float(r1["stress_at_10pc"])), float(r1["wall_s"]), 100 * float(r1["wall_s"]) / paper, tied_from + 1],
                 "adaptivity.md")
    assert r1["inclinations_deg"].split(" vs ")[0] == r1["inclinations_deg"].split(" vs ")[1]
    r3, r2 = reduced[("rough", "3e-3")], reduced[("rough", "1e-2")]
    check_phrase(md, r"3·10⁻³ and 10⁻² moved the peak by (\d+) % and (\d+) %", [100 * float(r3["peak"]), 100 * float(r2["peak"])],
                 "adaptivity.md")
    check_phrase(md, r"\(3·10⁻³: (\d+) % of the steps with (\S+) % of the points active\)",
                 [100 * float(r3["dem_work_ratio"]), 100 * float(r3["active_share_mean"])], "adaptivity.md")
    history = text("docs/history/adaptivity.md")
    check_phrase(history, r"\(first rule: smooth 3·10⁻⁴ (\S+) % of the steps at (\S+) ×, rough (\S+) % at (\S+) ×\)",
                 [100 * float(first[("smooth", "3e-4")]["dem_work_ratio"]), float(first[("smooth", "3e-4")]["l2_over_spread"]),
                  100 * float(first[("rough", "3e-4")]["dem_work_ratio"]), float(first[("rough", "3e-4")]["l2_over_spread"])],
                 "adaptivity.md")
    old = columns(os.path.join(DOCS, "history", "adaptivity", "first_rule_footing_to_2.8pc.csv"))["bearing_pressure"]
    ref = columns(os.path.join(DOCS, "footing", "nq", "load_settlement.csv"))["bearing_pressure_kpa"] * 1e3
    tri = {t: columns(os.path.join(d, "triaxial.csv"))["axial_stress"] for t, d in (
        ("0", os.path.join(DOCS, "adaptivity", "triaxial-0")), ("3e-4", os.path.join(DOCS, "history", "adaptivity", "first_rule_triaxial-3e-4")))}
    check_phrase(history, r"the footing's first two steps were (\d+) % and (\d+) % off, the 3D triaxial's second (\d+) % high",
                 [100 * abs(old[0] / ref[0] - 1), 100 * abs(old[1] / ref[1] - 1), 100 * (tri["3e-4"][1] / tri["0"][1] - 1)],
                 "adaptivity.md")


def test_3d_similarity_of_the_present_rule_is_its_files():
    from multiscale.analysis import friction_angle
    md = text("docs/adaptivity.md")
    rows = {r["tolerance"]: r for r in read_csv(os.path.join(DOCS, "adaptivity", "triaxial.csv"))}
    for r in rows.values():
        pct = lambda k: [100 * float(r[k])]  # noqa: E731
        check_row(md, f"triaxial {r['tolerance']}", [int(r["steps"])], pct("dem_work_ratio"), pct("active_share_mean"),
                  pct("active_share_last"), [int(r["transfers"])], pct("l2"),
                  None if r["tolerance"] == "twin" else [float(r["l2_over_spread"])], [float(r["phi_rms_deg"])],
                  pct("peak"), pct("stress_at_10pc"), where="adaptivity.md 3D")
    r, twin = rows["3e-4"], rows["twin"]
    assert float(r["l2_over_spread"]) == pytest.approx(float(r["l2"]) / float(twin["l2"]), abs=0.01)
    pct = lambda k: [100 * float(r[k])]  # noqa: E731
    sim, ref = (columns(os.path.join(DOCS, "adaptivity", f"triaxial-{t}", "triaxial.csv")) for t in ("3e-4", "0"))
    share = columns(os.path.join(DOCS, "adaptivity", "triaxial-3e-4", "active_share.csv"))["active_share"]
    n = int(r["steps"])
    assert sim["axial_stress"][0] == ref["axial_stress"][0] and share[0] == 1.0 and (share[1:] == share[1]).all()
    assert float(r["dem_work_ratio"]) == pytest.approx(sim["dem_steps_total"][:n].sum() / ref["dem_steps_total"][:n].sum(), abs=1e-4)
    check_phrase(md, r"The first step is tolerance 0's own \((\S+) kPa in both\); after it (\d+) of the (\d+) points were tied",
                 [-ref["axial_stress"][0] / 1e3, round(128 * (1 - share[1])), 128], "adaptivity.md 3D")
    k = int(np.argmax(-ref["axial_stress"]))
    assert k == int(np.argmax(-sim["axial_stress"]))
    phi = [np.array([friction_angle(a, l) for a, l in zip(c["axial_stress"], c["lateral_stress"])]) for c in (sim, ref)]
    check_phrase(md, r"The peak is tolerance 0's \((\d+) kPa at (\S+) %, before the paths part\), the curve lies (\S+) % \(L2\) from "
                     r"tolerance 0's and the mobilised friction angle (\S+)° \(RMS\) from it, for (\S+) % of the DEM steps",
                 [-ref["axial_stress"][k] / 1e3, 100 * ref["axial_strain"][k]] + pct("l2") +
                 [float(np.sqrt(np.mean((phi[0] - phi[1]) ** 2)))] + pct("dem_work_ratio"), "adaptivity.md 3D")
    assert float(r["phi_rms_deg"]) == pytest.approx(float(np.sqrt(np.mean((phi[0] - phi[1]) ** 2))), abs=1e-3)
    check_phrase(md, r"from it, for \S+ % of the DEM steps: (\S+) × the spread, where the twin lies (\S+) % and (\S+)° from it",
                 [float(r["l2_over_spread"]), 100 * float(twin["l2"]), float(twin["phi_rms_deg"])], "adaptivity.md 3D")
    base = json.load(open(os.path.join(DOCS, "triaxial", "summary.json")))
    check_phrase(md, r"(\d+) % of the strain in the middle half of the height in all three runs, the plane through the zone "
                     r"at (\d+)° from the horizontal \(tolerance 0\), (\d+)° \(3·10⁻⁴\) and (\d+)° \(twin\)",
                 [100 * base["strain_share_middle_half"], base["localisation"]["plane_inclination_deg"],
                  float(r["band_plane_deg"]), float(twin["band_plane_deg"])], "adaptivity.md 3D")
    shares = [base["strain_share_middle_half"]] + [float(x["strain_share_middle_half"]) for x in (r, twin)]
    assert max(shares) - min(shares) < 0.005  # "80 % in all three"


def test_finer_3d_run_so_far_is_its_summary():
    md = text("docs/triaxial_rves.md")
    folder = os.path.join(DOCS, "triaxial", "1024")
    s = json.load(open(os.path.join(folder, "summary.json")))
    rec = columns(os.path.join(folder, "curve.csv"))
    assert s["rves"] == 1024 and s["similarity"] == 3e-4 and s["steps"] == len(rec["axial_strain"])
    check_row(md, "reached so far", [100 * s["final_axial_strain"], s["steps"]], where="triaxial_rves.md 1024")
    check_row(md, "its peak", [s["peak_axial_stress"] / 1e3, 100 * s["axial_strain_at_peak"], s["phi_peak_deg"]],
              where="triaxial_rves.md 1024")
    check_row(md, "at 6 %", [s["phi_at_end_deg"], 100 * s["volumetric_strain_at_end"]], where="triaxial_rves.md 1024")
    check_row(md, "to 2 %, against the element test", [s["pre_peak_to_element_rms_deg"], s["pre_peak_to_element_max_deg"]],
              where="triaxial_rves.md 1024")
    check_row(md, "active share", [100 * s["active_share_mean"], 100 * s["active_share_last"], s["steps"]],
              where="triaxial_rves.md 1024")
    check_row(md, "its cost", [s["passes_per_step"], s["newton_iterations_mean"], s["carried_steps"], s["cutbacks"],
                               s["wall_time_s"] / 60, 2, s["projection"]["worker_seconds_per_rve_step"]],
              where="triaxial_rves.md 1024")
    loc = s["localisation"]
    check_row(md, "its localisation", [loc["points"], *(1e3 * v for v in loc["spreads_m"]), 100 * s["strain_share_middle_half"],
                                       s["points_middle_half"]], where="triaxial_rves.md 1024")
    base = json.load(open(os.path.join(DOCS, "triaxial", "summary.json")))
    check_phrase(md, r"Its peak is the 128-RVE run's to (\d+) % \((\S+) against (\S+) kPa, both at (\S+) %\)",
                 [100 * abs(s["peak_axial_stress"] / base["peak_axial_stress"] - 1), s["peak_axial_stress"] / 1e3,
                  base["peak_axial_stress"] / 1e3, 100 * s["axial_strain_at_peak"]], "triaxial_rves.md 1024")
    assert s["axial_strain_at_peak"] == base["axial_strain_at_peak"]
    check_phrase(md, r"its centroid at (\S+) of the height, the plane through it (\d+)° from the horizontal",
                 [loc["centroid_z_over_h"], loc["plane_inclination_deg"]], "triaxial_rves.md 1024")
    check_phrase(md, r"(\d+) points have lost their confinement", [s["loose_points_at_end"]], "triaxial_rves.md 1024")
    w = rec["wall_time_s"]
    check_phrase(md, r"(\d+) s a step on average from step 14, (\d+) s over the last ten", [w[13:].mean(), w[-10:].mean()],
                 "triaxial_rves.md 1024")
    p = s["projection"]
    check_phrase(md, r"8,192 RVEs on 80 cores at (\S+) h \((\S+) h of it the serial FEM\)",
                 [p["hours_100_steps"]["8192 RVEs on 80 cores"], p["serial_fem_hours_8192"]], "triaxial_rves.md 1024")
    assert w[-10:].mean() > w.mean()  # "an underestimate: its last steps cost more than its mean"
    check_phrase(md, r"the first took it to (\S+) % in (\d+) steps", [100 * s["final_axial_strain"], s["steps"]],
                 "triaxial_rves.md 1024")
    check_phrase(text("docs/adaptivity.md"), r"(\S+) % of the point-steps active to (\d+) %, (\S+) % at \d+ %",
                 [100 * s["active_share_mean"], 100 * s["final_axial_strain"], 100 * s["active_share_last"]], "adaptivity.md 1024")
