"""Population sharding over several devices (CMAConfig.devices): the same seed gives the same
run on 1 and 4 (virtual CPU) devices. The checks run in a subprocess so that
``--xla_force_host_platform_device_count`` applies before jax is imported."""
import json
import os
import subprocess
import sys
import textwrap

import pytest

from mjxgait.search.cmaes import CMAConfig

N_DEV = 4

SCRIPT = textwrap.dedent(r'''
    import json, sys
    import jax, jax.numpy as jnp, numpy as np
    from mjxgait.search.cmaes import CMAConfig
    from mjxgait.search.driver import run_cmaes
    from mjxgait.core.params import Param, ParamSpec

    assert jax.local_device_count() == %(n)d, jax.devices()
    spec = ParamSpec(tuple(Param(f"g.x{i}", 2.0, -3.0, 5.0) for i in range(6)))
    seen = []

    def sphere(theta):
        return -jnp.sum((theta - 1.0) ** 2, axis=-1)

    def nan_some(theta):                            # NaN where x0 > 2: failed candidates
        f = -jnp.sum((theta - 1.0) ** 2, axis=-1)
        return jnp.where(theta[:, 0] > 2.0, jnp.nan, f)

    def with_mask(theta):                           # (fitness, failed) form
        f = -jnp.sum(jnp.abs(theta - 0.5), axis=-1)
        return f, theta[:, 1] < 1.0

    out = {}
    for name, fn, kw in (("sphere", sphere, {}),
                         ("sphere_ipop", sphere, dict(restarts=1, tol_fun=1e9, stall_generations=3)),
                         ("nan", nan_some, {}),
                         ("mask_sep", with_mask, dict(strategy="sep_cma", chunk=3))):
        runs = {}
        for dev in (None, %(n)d, 0):
            seen.clear()
            cfg = CMAConfig(sigma_init=0.2, population=8, generations=8, seed=3, devices=dev, **kw)
            def recorded(theta, fn=fn):
                seen.append(theta.shape[0])         # block size seen by the fitness (trace time)
                return fn(theta)
            r = run_cmaes(recorded, spec, cfg, progress=False)
            h = np.asarray(r.history)
            h = np.delete(h, 5, axis=1)             # wall_s differs
            runs[str(dev)] = dict(theta=r.best_theta.tolist(), fit=float(r.best_fitness),
                                  hist=h.tolist(), pop=r.population, seen=sorted(set(seen)),
                                  fp=cfg.fingerprint())
        out[name] = runs
    json.dump(out, sys.stdout)
''')


@pytest.fixture(scope="module")
def runs():
    env = dict(os.environ, JAX_PLATFORMS="cpu",
               XLA_FLAGS=f"--xla_force_host_platform_device_count={N_DEV} "
                         "--xla_cpu_enable_concurrency_optimized_scheduler=false")
    p = subprocess.run([sys.executable, "-c", SCRIPT % {"n": N_DEV}], env=env, capture_output=True,
                       text=True, timeout=300)
    assert p.returncode == 0, p.stderr[-4000:]
    return json.loads(p.stdout.strip().splitlines()[-1])


@pytest.mark.parametrize("case", ["sphere", "sphere_ipop", "nan", "mask_sep"])
def test_sharded_run_identical_to_single_device(runs, case):
    one, many, all_ = runs[case]["None"], runs[case][str(N_DEV)], runs[case]["0"]
    for other in (many, all_):
        assert other["theta"] == one["theta"]            # bit-identical, not just close
        assert other["fit"] == one["fit"]
        assert other["hist"] == one["hist"]
        assert other["pop"] == one["pop"]
        assert other["fp"] == one["fp"]                  # devices is not in the resume fingerprint
    chunk = 3 if case == "mask_sep" else 10 ** 9        # chunk applies within a device's block
    assert max(one["seen"]) == min(chunk, one["pop"])    # one device: the whole population
    for other in (many, all_):                           # devices=N and 0 (= all 4): pop / 4 each
        assert max(other["seen"]) == min(chunk, other["pop"] // N_DEV)


def test_nan_case_really_failed_some(runs):
    hist = runs["nan"]["None"]["hist"]
    assert sum(row[3] for row in hist) > 0               # n_failed column


def test_population_not_divisible_raises():
    with pytest.raises(ValueError, match="not divisible by the 4 devices"):
        CMAConfig(population=10, devices=4)
    with pytest.raises(ValueError, match="max_population 20 is not divisible"):
        CMAConfig(population=8, devices=8, max_population=20)
    with pytest.raises(ValueError, match="devices"):
        CMAConfig(devices=-1)
    assert CMAConfig(devices=4).fingerprint() == CMAConfig().fingerprint()


def test_too_many_devices_raises():
    import jax
    n = jax.local_device_count()
    with pytest.raises(ValueError, match="local"):
        CMAConfig(population=4 * (n + 1), devices=n + 1).resolve_devices()


def test_distributed_env_parsing():
    from mjxgait.search.distributed import distributed_env, init_distributed_from_env
    assert distributed_env({}) is None
    assert init_distributed_from_env({}) is False                    # nothing set: jax untouched
    assert init_distributed_from_env({"JAX_COORDINATOR_ADDRESS": "h:1", "JAX_NUM_PROCESSES": "1",
                                      "JAX_PROCESS_ID": "0"}) is False
    kw = distributed_env({"JAX_COORDINATOR_ADDRESS": "h0:1234", "JAX_NUM_PROCESSES": "2",
                          "JAX_PROCESS_ID": "1", "JAX_LOCAL_DEVICE_IDS": "0,1"})
    assert kw == dict(coordinator_address="h0:1234", num_processes=2, process_id=1, local_device_ids=[0, 1])
    with pytest.raises(ValueError, match="missing JAX_PROCESS_ID"):
        distributed_env({"JAX_COORDINATOR_ADDRESS": "h:1", "JAX_NUM_PROCESSES": "2"})
    with pytest.raises(ValueError, match="0 <= JAX_PROCESS_ID"):
        distributed_env({"JAX_COORDINATOR_ADDRESS": "h:1", "JAX_NUM_PROCESSES": "2", "JAX_PROCESS_ID": "2"})
