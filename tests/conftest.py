import gc

import jax
import pytest

jax.config.update("jax_enable_x64", True)


@pytest.fixture(autouse=True, scope="module")
def _free_compiled_code():
    """Free compiled programs after each test module. XLA's CPU backend can crash (a
    segmentation fault inside the compiler) once one process has accumulated a lot of
    compiled code (jax-ml/jax#27201, patrick-kidger/equinox#972); the whole suite in one
    process did, three times out of three, with `imrax.RodasAdjoint` the default."""
    yield
    jax.clear_caches()
    gc.collect()
