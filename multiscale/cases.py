"""TOML case files -> validated, frozen dataclasses (and back to TOML).

Every parameter has one definition here: its section, type, default and range.
Relative paths (material.packing, problem.mesh_file) are resolved against the
current working directory (run from the project root); the resolved case written
into a run folder holds absolute paths.
"""
import dataclasses
import json
import math
import os
import tomllib


class CaseError(ValueError):
    """A case file or override that is not valid; the message names the key."""


def _f(default, lo=None, hi=None, lo_open=False):
    return dict(default=default, metadata=dict(kind=float, lo=lo, hi=hi, lo_open=lo_open))


def _i(default, lo=None, hi=None):
    return dict(default=default, metadata=dict(kind=int, lo=lo, hi=hi))


def _b(default):
    return dict(default=default, metadata=dict(kind=bool))


def _s(default, choices=None):
    return dict(default=default, metadata=dict(kind=str, choices=choices))


def _list(item, default=()):
    """A list of items (int, str, or a dataclass for an array of tables), held as a tuple."""
    return dict(default=tuple(default), metadata=dict(kind=tuple, item=item))


def field(spec):
    return dataclasses.field(default=spec["default"], metadata=spec["metadata"])


# ---------------------------------------------------------------- problems
# [problem] picks one of these by its type; each problem module (multiscale/problems/)
# reads its own table. The load parameter the [loading] section steps is the problem's.

@dataclasses.dataclass(frozen=True)
class Biaxial:
    """Plane-strain biaxial compression between platens, lateral pressure held constant;
    load parameter: axial strain (compression positive)."""
    type: str = field(_s("biaxial", ("biaxial",)))
    width: float = field(_f(0.05, lo=0, lo_open=True))
    height: float = field(_f(0.1, lo=0, lo_open=True))
    nx: int = field(_i(8, lo=1))
    ny: int = field(_i(16, lo=1))
    # gmsh .msh with physical groups bottom, top, lateral; when given, width/height/nx/ny are unused
    mesh_file: str = field(_s(""))
    platens: str = field(_s("smooth", ("smooth", "rough")))
    confining_pressure: float = field(_f(1e5, lo=0))  # Pa, positive = compression


@dataclasses.dataclass(frozen=True)
class Footing:
    """A rigid strip footing pushed into a plane-strain layer (the half x >= 0, symmetric about
    x = 0), the free surface under a surcharge; load parameter: settlement / footing width."""
    type: str = field(_s("footing", ("footing",)))
    # gmsh .msh with physical groups footing, surface, symmetry, side, base (meshes/footing.geo)
    mesh_file: str = field(_s("meshes/footing.msh"))
    surcharge: float = field(_f(1e5, lo=0))  # Pa on the free surface, and the initial isotropic stress
    # "displacement": a rigid footing pushed down (load parameter settlement / B);
    # "pressure": a flexible strip load (load parameter: net pressure / surcharge)
    control: str = field(_s("displacement", ("displacement", "pressure")))
    # rough: no horizontal slip under a rigid footing; smooth: free slip
    interface: str = field(_s("rough", ("rough", "smooth")))


@dataclasses.dataclass(frozen=True)
class Displacement:
    """u_component of a named boundary: rate x the load parameter (0: held fixed)."""
    boundary: str = field(_s(""))
    component: str = field(_s("x", ("x", "y")))
    rate: float = field(_f(0.0))  # m per unit of the load parameter


@dataclasses.dataclass(frozen=True)
class Pressure:
    """A normal pressure (compression positive) on a named boundary: value + rate x the load parameter."""
    boundary: str = field(_s(""))
    value: float = field(_f(0.0))  # Pa
    rate: float = field(_f(0.0))   # Pa per unit of the load parameter


@dataclasses.dataclass(frozen=True)
class MeshProblem:
    """Any plane-strain body from a gmsh mesh, its named boundaries held, moved or loaded as the
    case says ([[problem.displacement]] and [[problem.pressure]] tables); load parameter: 'load'."""
    type: str = field(_s("mesh", ("mesh",)))
    mesh_file: str = field(_s(""))
    # the isotropic stress every point starts from (compression positive): in equilibrium with
    # pressures of that value (an RVE packing is consolidated at it)
    initial_pressure: float = field(_f(0.0, lo=0))
    displacement: tuple = field(_list(Displacement))
    pressure: tuple = field(_list(Pressure))
    free: tuple = field(_list(str))  # named boundaries left traction-free


PROBLEMS = {"biaxial": Biaxial, "footing": Footing, "mesh": MeshProblem}


@dataclasses.dataclass(frozen=True)
class Loading:
    # the problem's load parameter (biaxial: axial strain; footing: settlement / footing width)
    increment: float = field(_f(1e-3, lo=0, hi=0.5, lo_open=True))
    target: float = field(_f(0.1, lo=0, hi=0.9, lo_open=True))
    steps: int = field(_i(0, lo=0))  # > 0: stop after this many steps even before the target


RATE_FACTOR = 4.0  # material.strain_rate "inertial": DEM steps per unit strain within k/4..4k


@dataclasses.dataclass(frozen=True)
class Material:
    type: str = field(_s("rve", ("rve", "linear_elastic")))
    packing: str = field(_s("rve/rve_400.yade.bin"))
    dem_steps_per_strain: float = field(_f(1e5, lo=0, lo_open=True))
    min_dem_steps: int = field(_i(2, lo=1))
    # "constant": every RVE takes dem_steps_per_strain (k); "inertial": each RVE k sqrt(p0/p), p its
    # mean stress at the step's start and p0 its initial one, so that its inertial number
    # I = (strain rate) d sqrt(rho/p) stays what k gives at p0 (within k/4..4k: p0/16..16 p0)
    strain_rate: str = field(_s("constant", ("constant", "inertial")))
    workers: int = field(_i(0, lo=0))  # 0 = number of cores
    # rollback: every Newton trial from the converged state (exact); continue: each trial
    # continues the previous one with only the change applied (cheaper, path-dependent)
    trial_mode: str = field(_s("rollback", ("rollback", "continue")))
    # quasi-static check: largest unbalanced-force ratio an RVE may have after a trial
    max_unbalanced: float = field(_f(0.02, lo=0, lo_open=True))
    # extra DEM steps (zero strain rate) an RVE above max_unbalanced may take to settle
    max_relax_steps: int = field(_i(1000, lo=0))
    # continue trials: an RVE whose strain increment changed by at most this (largest Mandel
    # component) since it last ran keeps its stress and tangent, unstepped; 0 = always run
    skip_strain_change: float = field(_f(0.0, lo=0))
    # "kr": each trial's Kruyt-Rothenburg tangent (eq. 1); "initial": the tangent at load, kept;
    # "perturbation": measured on each trial state by three probes of probe_strain
    tangent: str = field(_s("kr", ("kr", "initial", "perturbation")))
    probe_strain: float = field(_f(1e-4, lo=0, hi=0.05, lo_open=True))
    # "trial": a tangent per Newton trial; "step": the step's first trial's tangent is kept for
    # the rest of the step (a modified Newton; with the perturbation tangent, one set of probes
    # per step instead of per trial). Continue trials only.
    tangent_refresh: str = field(_s("trial", ("trial", "step")))
    # mixed fidelity (docs/footing.md): a Gauss point whose stress ratio q/|p| is below this is answered
    # by a cheap model fitted to its own RVE, sigma = sigma_rve + a D_rve (strain since its RVE last ran),
    # with sigma_rve, D_rve the RVE's last answer and tangent and a its secant factor (the RVE's work
    # over all its strain against D_rve's), not by a DEM run; it goes back to its RVE (for the rest of
    # the step, never the other way inside a step) once that predicted ratio reaches the threshold or
    # its strain since the last run passes surrogate_refresh. A point runs its RVE in the first step.
    # 0 = every point runs its RVE
    surrogate_ratio: float = field(_f(0.0, lo=0, hi=1.0))
    surrogate_refresh: float = field(_f(1e-3, lo=0, lo_open=True))
    # seconds a worker may take to answer before it counts as hung (its RVEs are then restarted
    # from the last checkpoint); 0: automatic, 20 x the slowest answer so far and at least 120 s
    reply_timeout: float = field(_f(0.0, lo=0))
    # at each checkpoint (where every packing is written and read back anyway), deal the RVEs to
    # the workers anew by their DEM steps in the last step, when that makes the slowest worker's
    # share 5 % smaller: band RVEs cost many times the others. The numbers do not change. Off by
    # default: it paid on the paper-size run's costs, and cost 11 % of wall time on the reduced
    # case with 4 RVEs per worker, whose costs move faster than checkpoints come (docs/scaling.md)
    rebalance: bool = field(_b(False))
    # heterogeneous RVE fields: packing holds "{seed}" and every Gauss point gets one of packing_seeds,
    # drawn by a generator seeded with assignment_seed; () = the one packing file everywhere
    packing_seeds: tuple = field(_list(int))
    assignment_seed: int = field(_i(1, lo=0))
    young: float = field(_f(1e8, lo=0, lo_open=True))
    poisson: float = field(_f(0.3, lo=-1, hi=0.4999, lo_open=True))


@dataclasses.dataclass(frozen=True)
class Newton:
    residual_rtol: float = field(_f(1e-2, lo=0, lo_open=True))
    # A step is in balance when its relative residual is below residual_rtol, or below
    # noise_factor x the DEM's noise floor (how far the residual of the converged state moves
    # when it is re-evaluated unchanged), but never above residual_cap.
    noise_factor: float = field(_f(1.5, lo=1))
    residual_cap: float = field(_f(3e-2, lo=0, lo_open=True))
    # opt-in: take a step's iterate after carry_after (or max_iterations) iterations if its residual
    # is under residual_cap, flag it (platen.csv "carried") and carry the imbalance into the next step
    carry_imbalance: bool = field(_b(False))
    # with carry_imbalance: carry from this iteration on (0 = only after max_iterations)
    carry_after: int = field(_i(0, lo=0))
    displacement_rtol: float = field(_f(1e-2, lo=0, lo_open=True))
    # opt-in: also accept an iterate whose residual is under residual_rtol while its correction still
    # moves it: it is in balance, and past that the corrections chase the DEM's noise along soft
    # directions (docs/speed_accuracy.md, section 4)
    accept_in_balance: bool = field(_b(False))
    # opt-in: accept an iterate under residual_rtol whose correction is no smaller than the last one:
    # the iteration has stopped contracting, and what the next corrections would do is drift along a
    # soft direction with the DEM's noise (what carry_after otherwise takes, later and flagged)
    accept_stalled: bool = field(_b(False))
    # "residual": in balance (residual tolerance above) and the correction under displacement_rtol;
    # "displacement": the correction alone, as in Guo & Zhao's code, with the residual under
    # residual_cap (past the peak the DEM's own scatter keeps it above residual_rtol)
    criterion: str = field(_s("residual", ("residual", "displacement")))
    max_iterations: int = field(_i(30, lo=1))
    max_cutbacks: int = field(_i(5, lo=0))
    cutback_factor: float = field(_f(0.5, lo=0, hi=0.99, lo_open=True))
    divergence_factor: float = field(_f(1e3, lo=1, lo_open=True))
    # "aitken": relax each correction by Aitken's delta-squared factor (fewer iterations when the
    # tangent is stiffer than the response, as the RVE's elastic tangent is after yield, and
    # convergence past the peak, where plain corrections with that tangent make things worse)
    acceleration: str = field(_s("aitken", ("none", "aitken", "anderson")))
    # with "aitken": the factor on a step's first correction, where Aitken has no two corrections to
    # fit one to yet (1: the plain correction)
    aitken_start: float = field(_f(1.0, lo=0.1, hi=10.0))
    anderson_depth: int = field(_i(5, lo=1))  # corrections Anderson mixing remembers
    # "previous": a step's first iterate is the last converged increment scaled to this step's
    # (a secant predictor: the first DEM pass then runs near the answer, not at the tangent's
    # guess); "none": it starts from zero in the interior, and iteration 0 re-evaluates the
    # converged state, which measures the noise floor the residual criterion widens by
    predictor: str = field(_s("none", ("none", "previous")))
    # A step that would shed the problem's resultant (the platen stress, the footing load) by more
    # than this fraction per nominal increment is taken again, and the steps after it, in steps of
    # refine_factor x the increment, doubling back once a step sheds less; every step below the
    # nominal one is iterated to a residual under refine_residual, nothing carried: the drop as a
    # shear band forms is steeper than a nominal step resolves (docs/paper.md, item 9); 0 = off
    refine_drop: float = field(_f(0.0, lo=0, hi=1))
    refine_factor: float = field(_f(0.125, lo=0, hi=1, lo_open=True))
    refine_residual: float = field(_f(3e-2, lo=0, lo_open=True))


@dataclasses.dataclass(frozen=True)
class Output:
    fields_every: int = field(_i(1, lo=0))       # 0 = never
    checkpoint_every: int = field(_i(10, lo=0))  # 0 = never
    gauss_every: int = field(_i(1, lo=0))        # 0 = never


@dataclasses.dataclass(frozen=True)
class Case:
    problem: Biaxial | Footing = Biaxial()
    loading: Loading = Loading()
    material: Material = Material()
    newton: Newton = Newton()
    output: Output = Output()


SECTIONS = {f.name: f.type for f in dataclasses.fields(Case)}
SECTIONS["problem"] = None  # by its type: PROBLEMS
# keys of earlier case files, with where they went (named in the error)
MOVED = {"geometry": "[problem]", "boundary": "[problem]",
         "loading.axial_strain_increment": "loading.increment", "loading.target_axial_strain": "loading.target"}
REQUIRED = ("problem.type", "material.type")  # nothing runs on defaults alone


@dataclasses.dataclass(frozen=True)
class Recipe:
    """The RVE recipe (yade_scripts.prepare_rve): Table 1 of the paper and the consolidation
    target. Read from a TOML [rve] table or command-line options, validated here."""
    particles: int = field(_i(400, lo=2, hi=100000))
    radius_min: float = field(_f(3e-3, lo=0, lo_open=True))
    radius_max: float = field(_f(7e-3, lo=0, lo_open=True))
    density: float = field(_f(2650.0, lo=0, lo_open=True))
    young: float = field(_f(600e6, lo=0, lo_open=True))
    stiffness_ratio: float = field(_f(0.8, lo=0))
    friction: float = field(_f(0.5, lo=0, hi=math.pi / 2))  # rad
    damping: float = field(_f(0.1, lo=0, hi=1.0))
    thickness: float = field(_f(0.1, lo=0, lo_open=True))
    pressure: float = field(_f(1e5, lo=0, lo_open=True))
    seed: int = field(_i(1, lo=0, hi=2 ** 31 - 1))
    timestep_factor: float = field(_f(1.0, lo=0, hi=10.0, lo_open=True))
    consolidation_tolerance: float = field(_f(1e-3, lo=0, hi=1.0, lo_open=True))
    unbalanced_tolerance: float = field(_f(1e-3, lo=0, hi=1.0, lo_open=True))
    max_consolidation_steps: int = field(_i(400000, lo=1, hi=10 ** 9))


@dataclasses.dataclass(frozen=True)
class ElementTest:
    """The pure-DEM drained biaxial element test of one RVE (yade_scripts.element_test)."""
    target: float = field(_f(0.1, lo=0, hi=0.5, lo_open=True))           # final axial strain
    confining: float = field(_f(1e5, lo=0, lo_open=True))                # lateral stress, Pa, positive
    dem_steps_per_strain: float = field(_f(1e5, lo=0, lo_open=True))
    every: float = field(_f(1e-3, lo=0, hi=0.5, lo_open=True))           # axial strain between records


def element_test(values):
    """Element-test parameters -> validated ElementTest."""
    e = _table("element_test", ElementTest, values)
    if e.every > e.target:
        raise CaseError(f"element_test.every must be <= element_test.target, got {e.every:g} > {e.target:g}")
    return e


def recipe(values):
    """A dict of RVE parameters (unknown keys refused) -> validated Recipe."""
    r = _table("rve", Recipe, values)
    if not r.radius_min < r.radius_max:
        raise CaseError(f"rve.radius_min ({r.radius_min:g}) must be < rve.radius_max ({r.radius_max:g})")
    return r


def check_section(section, values):
    """Validate keyword values of one section (for code that takes them as arguments, e.g. the
    RVE pool) with the same definitions as a case file; returns the dataclass."""
    return _table(section, SECTIONS[section], values)


def _check(section, f, value):
    key = f"{section}.{f.name}"
    m = f.metadata
    kind = m["kind"]
    if kind is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise CaseError(f"{key} must be a number, got {value!r}")
        value = float(value)
        if not math.isfinite(value):
            raise CaseError(f"{key} must be finite, got {value!r}")
        lo, hi = m["lo"], m["hi"]
        if lo is not None and (value <= lo if m["lo_open"] else value < lo):
            raise CaseError(f"{key} must be {'>' if m['lo_open'] else '>='} {lo:g}, got {value:g}")
        if hi is not None and value > hi:
            raise CaseError(f"{key} must be <= {hi:g}, got {value:g}")
    elif kind is tuple and dataclasses.is_dataclass(m["item"]):
        if not isinstance(value, (list, tuple)) or not all(isinstance(v, dict) for v in value):
            raise CaseError(f"{key} must be an array of tables ([[{key}]]), got {value!r}")
        value = tuple(_table(f"{key}[{i}]", m["item"], v) for i, v in enumerate(value))
    elif kind is tuple:
        if not isinstance(value, (list, tuple)) or not all(
                isinstance(v, m["item"]) and not isinstance(v, bool) for v in value):
            raise CaseError(f"{key} must be a list of {m['item'].__name__}s, got {value!r}")
        value = tuple(value)
    elif kind is bool:
        if not isinstance(value, bool):
            raise CaseError(f"{key} must be true or false, got {value!r}")
    elif kind is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise CaseError(f"{key} must be an integer{_lo(m)}, got {value!r}")
        if (m["lo"] is not None and value < m["lo"]) or (m["hi"] is not None and value > m["hi"]):
            raise CaseError(f"{key} must be an integer{_lo(m)}, got {value!r}")
    else:
        if not isinstance(value, str):
            raise CaseError(f"{key} must be a string, got {value!r}")
        if m["choices"] and value not in m["choices"]:
            raise CaseError(f"{key} must be one of {', '.join(map(repr, m['choices']))}, got {value!r}")
    return value


def _lo(m):
    lo = f" >= {m['lo']}" if m["lo"] is not None else ""
    return lo + (f" and <= {m['hi']}" if m["hi"] is not None else "")


def _table(section, cls, table):
    if not isinstance(table, dict):
        raise CaseError(f"{section} must be a section ([{section}]), got {table!r}")
    fields = {f.name: f for f in dataclasses.fields(cls)}
    values = {}
    for key, value in table.items():
        if key not in fields:
            moved = MOVED.get(f"{section}.{key}")
            raise CaseError(f"unknown key {section}.{key}" + (f" (now {moved})" if moved else
                            f" (known: {', '.join(fields)})"))
        values[key] = _check(section, fields[key], value)
    return cls(**values)


def from_dict(data):
    """Nested dict (as from tomllib) -> Case; raises CaseError naming the offending key."""
    if not isinstance(data, dict):
        raise CaseError("a case must be a table of sections")
    for key in REQUIRED:
        section, name = key.split(".")
        if not isinstance(data.get(section), dict) or name not in data[section]:
            raise CaseError(f"{key} is required (a case names at least its problem and its material: "
                            f"[problem] type = {' or '.join(map(repr, PROBLEMS))}, "
                            f"[material] type = {' or '.join(map(repr, Material.__dataclass_fields__['type'].metadata['choices']))})")
    sections = {}
    for name, table in data.items():
        if name not in SECTIONS:
            moved = MOVED.get(name)
            raise CaseError(f"unknown section [{name}]" + (f": its keys are now in {moved}" if moved else
                            f" (known: {', '.join(SECTIONS)})"))
        cls = SECTIONS[name]
        if name == "problem":
            kind = table.get("type")
            if not isinstance(kind, str) or kind not in PROBLEMS:
                raise CaseError(f"problem.type must be one of {', '.join(map(repr, PROBLEMS))}, got {kind!r}")
            cls = PROBLEMS[kind]
        sections[name] = _table(name, cls, table)
    case = Case(**sections)
    _cross_check(case)
    return case


def _cross_check(case):
    pr = case.problem
    if pr.type == "biaxial" and pr.mesh_file == "" and pr.platens == "smooth" and pr.nx % 2:
        raise CaseError(f"problem.nx must be even with smooth platens (the bottom-centre node "
                        f"is fixed in x), got {pr.nx}")
    if pr.type == "mesh":
        if not pr.mesh_file:
            raise CaseError("problem.mesh_file is required with problem.type = 'mesh'")
        for name in ("displacement", "pressure"):
            for i, item in enumerate(getattr(pr, name)):
                if not item.boundary:
                    raise CaseError(f"problem.{name}[{i}].boundary is required (a physical group of the mesh)")
    if pr.type == "footing" and pr.control == "pressure" and not pr.surcharge > 0:
        raise CaseError("problem.surcharge must be > 0 with problem.control = 'pressure' (the load parameter is "
                        f"the net footing pressure in units of it), got {pr.surcharge:g}")
    m = case.material
    if m.type == "rve" and bool(m.packing_seeds) != ("{seed}" in m.packing):
        raise CaseError("material.packing must hold \"{seed}\" exactly when material.packing_seeds is not empty "
                        f"(got packing {m.packing!r}, packing_seeds {list(m.packing_seeds)})")
    if m.skip_strain_change > 0 and m.surrogate_ratio > 0:
        # a point that comes back to its RVE inside a step has no previous answer to keep
        raise CaseError("material.skip_strain_change and material.surrogate_ratio cannot both be on, got "
                        f"{m.skip_strain_change:g} and {m.surrogate_ratio:g}")
    if case.material.skip_strain_change > 0 and case.material.trial_mode != "continue":
        raise CaseError("material.skip_strain_change must be 0 unless material.trial_mode is 'continue' "
                        f"(a rollback trial has no previous answer to keep), got {case.material.skip_strain_change:g}")
    if case.material.tangent_refresh != "trial" and case.material.trial_mode != "continue":
        raise CaseError("material.tangent_refresh must be 'trial' unless material.trial_mode is 'continue' "
                        f"(a rollback trial starts afresh), got {case.material.tangent_refresh!r}")
    if case.newton.aitken_start != 1.0 and case.newton.acceleration != "aitken":
        raise CaseError("newton.aitken_start must be 1 unless newton.acceleration is 'aitken', got "
                        f"{case.newton.aitken_start:g} with {case.newton.acceleration!r}")
    if case.loading.increment > case.loading.target:
        raise CaseError("loading.increment must be <= loading.target, got "
                        f"{case.loading.increment:g} > {case.loading.target:g}")


def parse_override(text):
    """'section.key=value' -> (section, key, value); value parsed as TOML, else a bare string."""
    if "=" not in text or "." not in text.split("=", 1)[0]:
        raise CaseError(f"--set expects section.key=value, got {text!r}")
    path, raw = text.split("=", 1)
    section, key = path.strip().split(".", 1)
    try:
        value = tomllib.loads(f"v = {raw.strip()}")["v"]
    except tomllib.TOMLDecodeError:
        value = raw.strip()
    return section, key, value


def load(path, overrides=()):
    """Read a TOML case file, apply 'section.key=value' overrides, validate, resolve paths."""
    try:
        with open(path, "rb") as fh:
            data = tomllib.load(fh)
    except OSError as exc:
        raise CaseError(f"cannot read case file {path}: {exc.strerror}") from exc
    except tomllib.TOMLDecodeError as exc:
        raise CaseError(f"{path}: invalid TOML: {exc}") from exc
    except UnicodeDecodeError:
        raise CaseError(f"{path}: not a text (UTF-8) TOML case file") from None
    return resolve_paths(from_dict(apply_overrides(data, overrides)))


def apply_overrides(data, overrides):
    data = {k: dict(v) if isinstance(v, dict) else v for k, v in data.items()}
    for text in overrides:
        section, key, value = parse_override(text)
        table = data.setdefault(section, {})
        if not isinstance(table, dict):
            raise CaseError(f"{section} must be a section")
        table[key] = value
    return data


def resolve_paths(case):
    def absolute(p):
        return os.path.abspath(p) if p else p
    return dataclasses.replace(
        case,
        problem=dataclasses.replace(case.problem, mesh_file=absolute(case.problem.mesh_file)),
        material=dataclasses.replace(case.material, packing=absolute(case.material.packing)))


def to_dict(case):
    return dataclasses.asdict(case)


def _toml_value(v):
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return repr(v) if math.isfinite(v) else ("nan" if v != v else ("inf" if v > 0 else "-inf"))
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, (tuple, list)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if isinstance(v, dict):  # an inline table (an array of tables' item)
        return "{" + ", ".join(f"{k} = {_toml_value(x)}" for k, x in v.items()) + "}"  # JSON string escapes are valid TOML basic-string escapes
    raise TypeError(f"cannot write {v!r} as TOML")


def to_toml(case):
    """The case as TOML text that ``tomllib`` reads back to the same Case."""
    lines = []
    for section, table in to_dict(case).items():
        lines.append(f"[{section}]")
        lines += [f"{k} = {_toml_value(v)}" for k, v in table.items()]
        lines.append("")
    return "\n".join(lines)


def differences(a, b):
    """Keys ('section.key') whose values differ between two cases."""
    da, db = to_dict(a), to_dict(b)
    return [f"{s}.{k}" for s in da for k in sorted(set(da[s]) | set(db[s])) if da[s].get(k) != db[s].get(k)]
