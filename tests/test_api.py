"""`import fosmc` exposes the main API, loaded on first use."""

import subprocess
import sys

import pytest

import fosmc


@pytest.mark.parametrize("name", fosmc.__all__)
def test_every_public_name_resolves(name):
    assert getattr(fosmc, name) is not None
    assert name in dir(fosmc)


def test_api_objects_are_the_modules_objects():
    from fosmc import metrics
    from fosmc.config import load_scenario
    from fosmc.result import Result
    from fosmc.simulate import simulate

    assert fosmc.load_scenario is load_scenario
    assert fosmc.Result is Result and fosmc.metrics is metrics
    # the submodule fosmc.simulate shares the function's name: it is callable as the function
    assert callable(fosmc.simulate) and fosmc.simulate.simulate is simulate


def test_simulate_is_callable_whatever_the_import_order():
    code = ("import fosmc.simulate as m, fosmc; from fosmc.simulate import simulate; "
            "s = fosmc.load_scenario('nominal').replace({'time.final': 0.05}); "
            "a = fosmc.simulate(s, 'ntsmc'); b = simulate(s, 'ntsmc'); c = m.simulate(s, 'ntsmc'); "
            "import numpy as np; assert np.array_equal(a.error, b.error) and np.array_equal(b.error, c.error)")
    subprocess.run([sys.executable, "-W", "error", "-c", code], check=True)


def test_unknown_name_is_an_attribute_error():
    with pytest.raises(AttributeError, match="no attribute 'simulat'"):
        fosmc.simulat  # noqa: B018


def test_import_is_lazy():
    code = "import sys, fosmc; assert 'numpy' not in sys.modules, 'eager'; fosmc.simulate; assert 'numpy' in sys.modules"
    subprocess.run([sys.executable, "-c", code], check=True)


def test_the_readme_loop_through_the_package():
    scn = fosmc.load_scenario("nominal").replace({"time.final": 0.1})
    res = fosmc.simulate(scn, "ntsmc")
    assert isinstance(res, fosmc.Result) and res.success[0]
    assert set(fosmc.metrics.summary(res)) >= {"l2_y", "l2_theta"}
