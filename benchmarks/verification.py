"""The verification tables: every figure the tests measure, as the pages show it.

Runs the tests of each section with ``pytest --record-figures`` (tests/figures.py: the tests
assert everything but their pins, which read these very tables, and record every figure) and
writes docs/results/verification_<section>.md: check, figure, measured, how it is asserted,
test. The pages include them; the pinned tests read their documented figures from them; and
tests/test_results_current.py fails when what its section measures (MEASURES) changed after
the table was written. Nothing is written unless every test of the sections run
passes.

    python benchmarks/verification.py [--only exact,mms,...] [--list]

The full set runs most of the test suite (about 12 min on two quiet cores).
"""

from __future__ import annotations

import argparse
import json
import re
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests"))
from figures import COLUMNS, TIGHT, escape, format_values

from chutefem.provenance import table_note

# section -> the tests whose figures its table holds (a file, or file::test)
SECTIONS = {
    "exact": (
        "tests/test_limits.py",
        "tests/test_fem_limits.py::test_flow_reaches_bagnold_state_far_downstream",
        "tests/test_fem_limits.py::test_coupled_reaches_fully_developed_state_of_outlet_heavy_flux",
        "tests/test_fem_limits.py::test_coupled_far_field_logit_galerkin",
        "tests/test_fem_conservative.py::test_far_field_is_fully_developed_state_of_inlet_fluxes",
        "tests/test_marching.py::test_flow_tends_to_bagnold_state",
        "tests/test_marching.py::test_coupled_tends_to_fully_developed_state_of_the_outlet_heavy_flux",
        "tests/test_marching.py::test_segregation_conserves_heavy_flux_and_tends_to_equilibrium",
        "tests/test_marching_conservative.py::test_far_field_is_fully_developed_state_of_inlet_fluxes",
        "tests/test_marching_conservative.py::test_flow_scene_conserves_and_tends_to_bagnold_state",
    ),
    "mms": ("tests/test_fem_mms.py",),
    "conservation": (
        "tests/test_fem_limits.py::test_f_in_unit_interval_every_case",
        "tests/test_fem_limits.py::test_mass_flux_every_column_default_case",
        "tests/test_fem_limits.py::test_mass_flux_every_column_coarse",
        "tests/test_fem_limits.py::test_mass_flux_every_column_table_inlet",
        "tests/test_fem_limits.py::test_mass_flux_every_column_segregation_scene",
        "tests/test_fem_limits.py::test_segregation_scene_box_flux_is_exact_at_every_nx",
        "tests/test_fem_limits.py::test_segregation_scene_flux_drift_is_a_discretisation_error",
        "tests/test_fem_conservative.py::test_every_flux_conserved_at_every_column",
        "tests/test_fem_conservative.py::test_paper_model_drifts_where_conservative_does_not",
        "tests/test_fem_drift.py",
        "tests/test_marching.py::test_flux_constraint_and_bounds_at_every_station",
        "tests/test_marching_conservative.py::test_default_case_conserves_volume_mass_and_heavy_flux_at_every_station",
        "tests/test_marching_conservative.py::test_segregation_scene_paper_and_conservative_forms_coincide",
    ),
    "marching_orders": (
        "tests/test_marching.py::test_order_in_dx_is_two_flow_scene",
        "tests/test_marching.py::test_order_in_nxi_is_two_flow_scene",
        "tests/test_marching.py::test_order_in_nxi_segregation_scene",
        "tests/test_marching.py::test_order_in_nxi_coupled_scene_with_surface_grading",
        "tests/test_marching_conservative.py::test_order_in_nxi_coupled_conservative_graded",
        "tests/test_marching_conservative.py::test_order_in_dx_from_a_developed_station",
    ),
    "lengths": ("tests/test_development_lengths.py",),
    "fem_marching": (
        "tests/test_fem_surface.py",
        "tests/test_compare.py",
        "tests/test_crosscheck.py",
        "tests/test_fem_limits.py::test_the_default_case_is_in_the_paper_class_and_within_its_bounds",
        "tests/test_fem_mpi.py::test_one_and_two_ranks_agree",
    ),
    "stiff": ("tests/test_stiff.py",),
    "surface_closure": ("tests/test_surface_closure.py",),
    "sensitivity": (
        "tests/test_sensitivity.py",
        "tests/test_calibration.py",
        "tests/test_fem_mpi.py::test_sensitivity_one_and_two_ranks_agree",
    ),
    "mixtures": (
        "tests/test_mixture_closures.py",
        "tests/test_limits.py::test_ternary_state_against_shooting_in_y",
        "tests/test_limits.py::test_mixture_state_fractions_are_exponentials_of_one_function_of_depth",
        "tests/test_limits.py::test_mixture_state_of_two_equal_densities_is_the_binary",
        "tests/test_limits.py::test_segregation_limit_of_a_ternary_conserves_every_species_flux",
        "tests/test_mixture_solvers.py",
        "tests/test_mixture_convergence.py",
        "tests/test_mixture_mms.py",
    ),
}
# what each table measures: the modules whose figures it shows and the tests that measure them
# (tests/test_results_current.py: a table is stale once one of them changed; "@case": results_manifest.py)
MEASURES = {
    "verification_exact": (
        "@case", "chutefem/fem", "chutefem/marching", "tests/figures.py", "tests/conftest.py",
        "tests/test_limits.py", "tests/test_fem_limits.py", "tests/test_fem_conservative.py",
        "tests/test_marching.py", "tests/test_marching_conservative.py",
    ),
    "verification_mms": (
        "@case", "chutefem/fem", "tests/figures.py", "tests/test_fem_mms.py",
    ),
    "verification_conservation": (
        "@case", "chutefem/fem", "chutefem/marching", "chutefem/runs", "tests/figures.py", "tests/conftest.py",
        "tests/test_fem_limits.py", "tests/test_fem_conservative.py", "tests/test_fem_drift.py",
        "tests/test_marching.py", "tests/test_marching_conservative.py",
    ),
    "verification_marching_orders": (
        "@case", "chutefem/marching", "tests/figures.py", "tests/conftest.py", "tests/test_marching.py",
        "tests/test_marching_conservative.py",
    ),
    "verification_lengths": (
        "@case", "chutefem/marching", "chutefem/runs", "tests/figures.py", "tests/conftest.py",
        "tests/test_development_lengths.py",
    ),
    "verification_fem_marching": (
        "@case", "chutefem/fem", "chutefem/marching", "chutefem/runs", "chutefem/cli.py", "tests/figures.py",
        "tests/conftest.py", "tests/test_fem_surface.py", "tests/test_compare.py", "tests/test_crosscheck.py",
        "tests/test_fem_limits.py", "tests/test_fem_mpi.py", "tests/mpi_partition.py",
    ),
    "verification_stiff": (
        "@case", "chutefem/fem", "chutefem/marching", "chutefem/runs", "chutefem/cli.py", "chutefem/errors.py",
        "tests/figures.py", "tests/conftest.py", "tests/test_stiff.py",
    ),
    "verification_surface_closure": (
        "@case", "chutefem/marching", "chutefem/fem", "chutefem/runs", "postprocess/surface_closure.py",
        "tests/figures.py", "tests/test_surface_closure.py",
    ),
    "verification_sensitivity": (
        "@case", "chutefem/parameters.py", "chutefem/fem", "chutefem/marching", "chutefem/runs", "chutefem/cli.py",
        "tests/figures.py", "tests/test_sensitivity.py", "tests/test_calibration.py", "tests/test_fem_mpi.py",
    ),
    "verification_mixtures": (
        "@case", "chutefem/fem", "chutefem/marching", "chutefem/runs", "chutefem/solution.py", "tests/figures.py",
        "tests/conftest.py", "tests/test_mixture_closures.py", "tests/test_limits.py",
        "tests/test_mixture_solvers.py", "tests/test_mixture_convergence.py", "tests/test_mixture_mms.py",
        "tests/test_fem_mms.py",
    ),
}
REMARK = ("Every figure the tests named measured in that run (`pytest --record-figures`, tests/figures.py): "
          "pins hold the figure within 1 % of this table, bounds lie within 1.5x of it, orders are held "
          "against theory.")


def section_of(test: str, sections: dict[str, tuple[str, ...]]) -> str | None:
    """The section whose selection (the longest matching) holds the test id ``test``."""
    best, length = None, -1
    for name, selections in sections.items():
        for sel in selections:
            sel = sel.removeprefix("tests/")
            if (test == sel or test.startswith(sel + "::") or test.startswith(sel + "[")) and len(sel) > length:
                best, length = name, len(sel)
    return best


def table_rows(records: list[dict]) -> list[str]:
    """The Markdown rows: the check and the test on the first row of each test."""
    rows = ["| " + " | ".join(COLUMNS) + " |", "|" + "---|" * len(COLUMNS)]
    last = None
    for r in records:
        first = r["test"] != last
        last = r["test"]
        cells = [escape(r["check"]) if first else "", escape(r["figure"]), format_values(r["kind"], r["values"]),
                 escape(r["asserted"]), f"`{r['test']}`" if first else ""]
        rows.append("| " + " | ".join(cells) + " |")
    return rows


def run_tests(selections: list[str]) -> list[dict]:
    """The records of one pytest run over ``selections``; exits non-zero, naming the failures, if any fails."""
    with tempfile.TemporaryDirectory(prefix="chutefem_verification_") as tmp:
        target = Path(tmp) / "figures.json"
        cmd = [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", "--record-figures", str(target),
               *selections]
        res = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True)
        if res.returncode != 0:
            failed = [ln for ln in res.stdout.splitlines() if ln.startswith(("FAILED", "ERROR"))]
            raise SystemExit(f"the tests failed (pytest exit {res.returncode}); no table written:\n"
                             + ("\n".join(failed) or res.stdout[-3000:] + res.stderr[-3000:]))
        return json.loads(target.read_text())


def loose_bounds(records: list[dict]) -> list[str]:
    """The recorded bounds more than 1.5x from the figure they hold (the pinned tests reject them
    against the table; a recording run checks them here, so that no table documents one)."""
    out = []
    for r in records:
        m = re.match(r"^([≤>]) ([0-9.eE+-]+)$", r["asserted"])
        if not m or r["kind"] not in ("below", "above"):
            continue
        limit, values = float(m.group(2)), [abs(v) for v in r["values"]]
        loose = limit > TIGHT * max(values) if m.group(1) == "≤" else limit < min(values) / TIGHT
        if loose:
            out.append(f"{r['test']}: {r['figure']} = {format_values('below', r['values'])}, {r['asserted']}")
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--only", default=",".join(SECTIONS), help="comma-separated sections")
    ap.add_argument("--list", action="store_true", help="print the sections and their tests")
    a = ap.parse_args()
    names = a.only.split(",")
    unknown = sorted(set(names) - set(SECTIONS))
    if unknown:
        raise SystemExit(f"--only: unknown section(s) {', '.join(unknown)}; the sections are {', '.join(SECTIONS)}")
    if a.list:
        for name in names:
            print(name, *SECTIONS[name], sep="\n  ")
        return
    chosen = {n: SECTIONS[n] for n in names}
    note = table_note(sys.argv, ROOT)  # the code that measures: the tree as the tests start
    records = run_tests([s for sel in chosen.values() for s in sel])
    loose = loose_bounds(records)
    if loose:
        raise SystemExit("bounds more than 1.5x from the figures they hold; tighten them (no table written):\n"
                         + "\n".join(loose))
    for name in names:
        # a test belongs to the section whose selection names it most closely, whichever sections ran
        mine = [r for r in records if section_of(r["test"], SECTIONS) == name]
        if not mine:
            raise SystemExit(f"section {name}: its tests recorded no figure")
        target = ROOT / "docs" / "results" / f"verification_{name}.md"
        target.write_text(f"{note} {REMARK}\n\n" + "\n".join(table_rows(mine)) + "\n")
        print(f"wrote {target.relative_to(ROOT)} ({len(mine)} figures)")


if __name__ == "__main__":
    main()
