# multiscale before any bench module loads numpy: it pins OpenBLAS's kernels, as in a run, so that
# the forms a benchmark JIT-compiles in its own process (and caches for every later run) are
# tabulated as a run's are (tests/conftest.py, docs/reliability.md)
import multiscale  # noqa: F401
