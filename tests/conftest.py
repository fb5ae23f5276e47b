import gc
import os

# Before jax and equinox are imported (equinox reads it once): equinox's runtime checks as
# NaN, as the `imrax` command runs them, so that programs can be exported to the cache.
os.environ.setdefault("EQX_ON_ERROR", "nan")
# One XLA thread per process: the suite runs one worker per core (pytest-xdist, `-n auto` in
# pyproject.toml), and a single solve is a chain of small operations that ran ~2x faster on
# this 2-core machine without XLA's intra-op threads (README, docs/performance.md).
_flags = os.environ.get("XLA_FLAGS", "")
if "xla_cpu_multi_thread_eigen" not in _flags:
    os.environ["XLA_FLAGS"] = (
        _flags + " --xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1"
    ).strip()

import jax  # noqa: E402
import pytest  # noqa: E402

jax.config.update("jax_enable_x64", True)
# As diffrax's and equinox's suites do: no implicit promotion between array dtypes (an int
# array times a float array is an error here, not a silent float), so that the package never
# relies on it. Python scalars stay weakly typed.
jax.config.update("jax_numpy_dtype_promotion", "strict")

from imrax import _cache  # noqa: E402

# The suite uses the program cache as the command does (`imrax.cache`: exported programs and
# JAX's compilation cache, in IMRAX_CACHE_DIR or the user cache directory), so a program
# traced by one test module is loaded, not traced again, by the next; IMRAX_NO_CACHE=1 runs
# the suite without it.
_cache.enable()


@pytest.fixture(autouse=True, scope="module")
def _free_compiled_code():
    """Free compiled programs after each test module. XLA's CPU backend can crash (a
    segmentation fault inside the compiler) once one process has accumulated a lot of
    compiled code (jax-ml/jax#27201, patrick-kidger/equinox#972); the whole suite in one
    process did, three times out of three, with `imrax.RodasAdjoint` the default."""
    yield
    jax.clear_caches()
    _cache.forget()
    gc.collect()
