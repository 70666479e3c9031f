"""The Python API (chutefem/api.py) as a newcomer meets it: the session of docs/api.md runs as written."""

import re
from pathlib import Path

import numpy as np
import pytest
from conftest import ROOT

import chutefem

API_PAGE = ROOT / "docs" / "api.md"


def python_blocks(page: Path) -> list[str]:
    """The ```python code blocks of a markdown page, in order."""
    return re.findall(r"^```python\n(.*?)^```$", page.read_text(), flags=re.S | re.M)


@pytest.fixture(scope="module")
def session(tmp_path_factory):
    """Every python block of docs/api.md run in order in one namespace, in a folder that holds a copy of
    cases/ (as a clone of the repository does)."""
    import os
    import shutil

    here, work = os.getcwd(), tmp_path_factory.mktemp("api_session")
    shutil.copytree(ROOT / "cases", work / "cases")
    os.chdir(work)
    namespace: dict = {}
    try:
        for block in python_blocks(API_PAGE):
            exec(compile(block, str(API_PAGE), "exec"), namespace)  # the page's own code
    finally:
        os.chdir(here)
    namespace["work"] = work
    return namespace


def test_the_page_has_the_session():
    assert len(python_blocks(API_PAGE)) >= 6


def test_the_session_solves_writes_reads_and_differentiates(session):
    sol, march, back, sens = session["sol"], session["march"], session["back"], session["sens"]
    assert isinstance(sol, chutefem.Solution) and sol.method == "fem" and march.method == "marching"
    assert sol.summary["converged"] and sol.summary["flux_error"] < 1e-11
    assert back.summary["h_outlet"] == sol.summary["h_outlet"]
    np.testing.assert_array_equal(back.fields["f"], sol.fields["f"])
    assert (session["work"] / session["folder"] / "summary.json").is_file()
    assert sens.mode in ("forward", "adjoint") and set(sens.parameters) == {"material.c", "chute.theta_deg"}
    assert np.isfinite(sens.derivative("h", "chute.theta_deg"))
    assert session["iterations"] > 0 and session["reason"] > 0


def test_public_names_resolve_lazily():
    for name in chutefem.__all__:
        assert getattr(chutefem, name) is not None
    with pytest.raises(AttributeError):
        chutefem.no_such_name  # noqa: B018


def test_a_solution_read_back_cannot_be_written(session):
    with pytest.raises(ValueError, match="cannot be written"):
        session["back"].write("elsewhere")


def test_api_errors_are_the_packages(tmp_path):
    from chutefem.errors import InputError

    with pytest.raises(InputError, match="chute.theta_deg"):
        chutefem.load_case(overrides=["chute.theta_deg=95"])
    with pytest.raises(InputError, match="flowing window"):
        chutefem.solve(chutefem.load_case(overrides=["chute.theta_deg=45"]))
