import os

import jax
import jax.numpy as jnp


def test_conftest_entry_point_enables_float64_and_the_mjx_cpu_flag():
    assert jnp.zeros(()).dtype == jnp.float64
    assert "--xla_cpu_use_fusion_emitters=false" in os.environ["XLA_FLAGS"]


def test_importing_the_library_does_not_flip_x64():
    import subprocess
    import sys

    code = "import fogpr_jax, jax.numpy as jnp; print(jnp.zeros(()).dtype)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "float32"
