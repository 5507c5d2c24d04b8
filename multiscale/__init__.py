"""multiscale: hierarchical FEM x DEM simulation of granular soils."""
import os


def cpuinfo(key):
    """The first value of key ("flags", "model name") in /proc/cpuinfo, or "" where there is none."""
    try:
        with open("/proc/cpuinfo") as f:
            return next((line.split(":", 1)[1].strip() for line in f if line.split(":", 1)[0].strip() == key), "")
    except OSError:
        return ""


def _pin_blas_kernels():
    """OpenBLAS picks its kernels by the CPU it finds, and kernels of different CPUs round
    differently: on one host the reduced case's curve moved by up to 6 % between OpenBLAS's
    Haswell and Sandybridge kernels, 12 % with Prescott's (the DEM's chaos grows a last-digit
    difference), so a run could not be repeated bit for bit on another kind of x86 host. Every x86 host with AVX2 and
    FMA runs the Haswell kernels: pin them there, before numpy (or PETSc) loads OpenBLAS, unless
    the user chose a kernel. Workers inherit the environment."""
    if "OPENBLAS_CORETYPE" not in os.environ and {"avx2", "fma"} <= set(cpuinfo("flags").split()):
        os.environ["OPENBLAS_CORETYPE"] = "Haswell"


_pin_blas_kernels()

__version__ = "0.1.0"
