"""Shared fixtures: small real RVE packings prepared once per test session."""
import functools
import inspect
import os
import subprocess
import sys

# multiscale before anything loads numpy: it pins OpenBLAS's kernels, as in a run. The forms this
# process JIT-compiles go into the cache every later run loads them from, and their tables of basis
# values, computed with OpenBLAS's own choice of kernels, differed in the last digit: a run after
# `make test` then took other bits from step 1 on (docs/reliability.md)
import multiscale  # noqa: F401
import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def prepare(out, particles, seed=1, dim=2):
    extra = ["--dim", "3"] if dim == 3 else []
    subprocess.run([sys.executable, "-m", "yade_scripts.prepare_rve", "--particles", str(particles),
                    "--seed", str(seed), "--out", str(out)] + extra, check=True, cwd=ROOT,
                   stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    return str(out)


@pytest.fixture(scope="session")
def rve60(tmp_path_factory):
    return prepare(tmp_path_factory.mktemp("rve") / "rve_60.yade.bin", 60)


@pytest.fixture(scope="session")
def shipped_rve100():
    """rve/rve_100.yade.bin, the demo's packing (make rve/rve_100.yade.bin), made here if it is not yet
    (the same recipe and seed: the same packing): the tests that recompute a doc's numbers need it."""
    path = os.path.join(ROOT, "rve", "rve_100.yade.bin")
    if not os.path.isfile(path):
        os.makedirs(os.path.dirname(path), exist_ok=True)
        prepare(path, 100)
    return path


@pytest.fixture(scope="session")
def rve100(tmp_path_factory):
    return prepare(tmp_path_factory.mktemp("rve") / "rve_100.yade.bin", 100)


@pytest.fixture(scope="session")
def rve3d(tmp_path_factory):
    """A 3D packing of 200 spheres (yade_scripts.dem3d)."""
    return prepare(tmp_path_factory.mktemp("rve") / "rve3d_200.yade.bin", 200, dim=3)


def alive_groups(pgids):
    """Those of the given process groups (one per worker) that still hold a live process."""
    from multiscale.workers import group_alive
    return {g for g in pgids if group_alive(g)}


FRESH = "MULTISCALE_TEST_IN_FRESH_PROCESS"


def in_fresh_process(test):
    """Run a test that hosts YADE scenes (and forks) in the test process in a pytest process of
    its own instead, started as a worker starts: one thread for OpenMP and OpenBLAS before numpy
    loads. In the suite's process other tests have loaded numpy, dolfinx and MPI first; there a
    scene's numbers moved in the last digit and a forked copy could hang."""
    @functools.wraps(test)
    def wrapper(*args, **kwargs):
        if os.environ.get(FRESH) == test.__name__:
            return test(*args, **kwargs)
        env = dict(os.environ, OMP_NUM_THREADS="1", OPENBLAS_NUM_THREADS="1", MKL_NUM_THREADS="1")
        env[FRESH] = test.__name__
        r = subprocess.run([sys.executable, "-m", "pytest", "-q", "-x", "-p", "no:cacheprovider",
                            f"{inspect.getfile(test)}::{test.__name__}"], cwd=ROOT, env=env,
                           capture_output=True, text=True, timeout=600)
        assert r.returncode == 0, r.stdout[-4000:] + r.stderr[-2000:]
    return wrapper


# a 1 x 2 rectangle whose sides are the physical curves bottom, right, top, left
BLOCK_GEO = """Point(1) = {0, 0, 0}; Point(2) = {1, 0, 0}; Point(3) = {1, 2, 0}; Point(4) = {0, 2, 0};
Line(1) = {1, 2}; Line(2) = {2, 3}; Line(3) = {3, 4}; Line(4) = {4, 1};
Curve Loop(1) = {1, 2, 3, 4}; Plane Surface(1) = {1};
Physical Curve("bottom") = {1}; Physical Curve("right") = {2}; Physical Curve("top") = {3};
Physical Curve("left") = {4}; Physical Surface("soil") = {1};
"""


def block_mesh(directory, cell, nodes_x, nodes_y):
    """The 1 x 2 block's .msh file in directory: structured quadrilaterals of nodes_x x nodes_y
    nodes (affine cells), or unstructured triangles of size 0.4."""
    from multiscale import fem
    geo = os.path.join(str(directory), "block.geo")
    with open(geo, "w") as f:
        f.write(BLOCK_GEO + (f"Transfinite Curve{{1, 3}} = {nodes_x}; Transfinite Curve{{2, 4}} = {nodes_y}; "
                             "Transfinite Surface{1}; Recombine Surface{1};\n" if cell == "quadrilateral"
                             else "Mesh.CharacteristicLengthMax = 0.4;\n"))
    return str(fem.make_msh(geo, os.path.join(str(directory), "block.msh")))
