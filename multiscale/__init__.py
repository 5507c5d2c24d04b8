"""multiscale: hierarchical FEM x DEM simulation of granular soils."""
import os


def _pin_blas_kernels():
    """OpenBLAS picks its kernels by the CPU it finds, and kernels of different CPUs round
    differently: on one host the reduced case's curve moved by up to 10 % between OpenBLAS's
    Haswell and Sandybridge kernels (the DEM's chaos grows a last-digit difference), so a run
    could not be repeated bit for bit on another kind of x86 host. Every x86 host with AVX2 and
    FMA runs the Haswell kernels: pin them there, before numpy (or PETSc) loads OpenBLAS, unless
    the user chose a kernel. Workers inherit the environment."""
    if "OPENBLAS_CORETYPE" in os.environ:
        return
    try:
        with open("/proc/cpuinfo") as f:
            flags = next((line.split(":", 1)[1].split() for line in f if line.startswith("flags")), [])
    except OSError:
        return
    if {"avx2", "fma"} <= set(flags):
        os.environ["OPENBLAS_CORETYPE"] = "Haswell"


_pin_blas_kernels()

__version__ = "0.1.0"
