"""The README's Python example runs as written: the first ```python block of README.md, executed in a fresh
namespace from the repository root (so its paths such as tests/data/... resolve), gives calibrations that
correct their data and errors a user would believe. Run by ctest (Python.Pytest) with
PYTHONPATH=build/<preset>/python, as the rest of python/tests."""

import contextlib
import io
import math
import os
import pathlib
import re

import numpy as np
import pytest

import magbench

SOURCE = pathlib.Path(os.environ.get("MAGBENCH_SOURCE_DIR", pathlib.Path(__file__).resolve().parents[2]))


def readme_example():
    blocks = re.findall(r"^```python\n(.*?)^```", (SOURCE / "README.md").read_text(), re.S | re.M)
    assert blocks, "README.md has no ```python block"
    return blocks[0]


@pytest.fixture(scope="module")
def ran():
    """The example run once, as a user runs it from the checkout: (its namespace, what it printed)."""
    namespace = {"__name__": "__readme__"}
    printed = io.StringIO()
    cwd = os.getcwd()
    os.chdir(SOURCE)
    try:
        with contextlib.redirect_stdout(printed):
            exec(compile(readme_example(), "README.md (python block)", "exec"), namespace)
    finally:
        os.chdir(cwd)
    return namespace, printed.getvalue()


def test_the_readme_python_example_runs_and_prints(ran):
    _, printed = ran
    assert printed.strip(), "the example prints nothing"
    assert not re.search(r"\b(nan|inf)\b", printed, re.I), printed


def test_the_readme_python_example_gives_calibrations_that_correct_their_data(ran):
    namespace, _ = ran
    values = list(namespace.values())
    calibrations = [v for v in values if isinstance(v, magbench.Calibration)]
    assert calibrations, "the example makes no calibration"
    # The data the example holds: arrays it read, and the samples of the recordings it simulated.
    arrays = [v for v in values if isinstance(v, np.ndarray) and v.ndim == 2 and v.shape[0] >= 10]
    arrays += [v.samples for v in values if isinstance(v, magbench.Simulation)]
    for cal in calibrations:
        assert cal.converged, cal.message
        assert np.all(np.isfinite(cal.offset)) and np.all(np.isfinite(cal.matrix))
        assert math.isfinite(cal.field) and cal.field > 0.0
        # Each calibration puts the samples it was fitted on (one of the arrays) on a sphere of radius field:
        # every recording used here spreads by a few percent at most once corrected.
        spreads = [np.std(np.linalg.norm(cal.apply(a), axis=1)) / cal.field for a in arrays
                   if a.shape[1] == cal.offset.shape[0]]
        assert spreads and min(spreads) < 0.05, spreads


def test_the_readme_python_example_scores_its_simulation_as_accurate(ran):
    namespace, _ = ran
    scores = [v for v in namespace.values() if isinstance(v, dict) and "offset_error" in v]
    assert scores, "the example scores no calibration against its simulation's truth"
    for errors in scores:  # magbench.evaluate's dicts: a full fit of low-noise simulated data
        assert errors["offset_error_relative"] < 0.01, errors
        assert errors["heading_rms_error_deg"] < 1.0, errors
