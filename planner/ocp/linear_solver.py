r"""The KKT factorization Ipopt uses in the planner: MUMPS, or our sparse LDL^T.

Ipopt spends most of a lap solve factorizing its KKT system, one factorization per
iteration. MUMPS took about 2 ms per factorization of the 5 m lap (5,258 unknowns),
mostly on work that does not pay at this size (its analysis, scaling and many small
fronts). ``planner/ocp/kkt_ldl.cpp`` is a plain sparse LDL^T with a fill-reducing order
fixed in advance and no pivoting, about 0.6 ms per factorization (its structure is
analysed once per process and problem). It is compiled once
(:func:`planner.ocp.compiling.compile_library`) and handed to Ipopt through its HSL loader:
it has MA27's calling convention, so Ipopt's options are ``linear_solver = "ma27"`` and
``hsllib = <library>``. It is not HSL's MA27.

Without pivoting the order must avoid leading blocks that are singular by their
structure: a constraint's multiplier (a zero diagonal) is eliminated only after a
variable it couples to, and each variable admits one multiplier. Ipopt's iterates are
then those of MUMPS up to rounding: the same iterations and objectives within 7e-16
over the benchmark's 132 thetas, and a lap solve in about 0.57x the time
(``benchmarks/bench_planner.py``, ``cold_vs_previous``).
Where a factorization is inaccurate all the same, Ipopt's solve would not converge, and
:class:`planner.ocp.lap_planner.LapPlanner` re-solves such a lap with MUMPS. The planner's
receding-horizon windows use it too when Ipopt solves them (``solver="ipopt"``, and
FATROP's fallback).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from planner.ocp.compiling import compile_library

SOURCE = Path(__file__).with_name("kkt_ldl.cpp")


def ldl_library(cache_dir: Path | None = None) -> Path:
    r"""The compiled ``planner/ocp/kkt_ldl.cpp`` (compiled on first use, then cached).

    Linked with ``-z nodelete`` so that the orders it caches survive Ipopt's ``dlclose``
    after each solve.

    Raises:
        planner.ocp.compiling.CompileError: If it cannot be compiled.
    """
    return compile_library(SOURCE.read_text(), "pkpbo_kkt_ldl", "c++", ("-O3", "-Wl,-z,nodelete"), cache_dir)


def ldl_options(cache_dir: Path | None = None) -> dict[str, Any]:
    r"""Ipopt options (CasADi ``nlpsol`` keys) that factorize with :func:`ldl_library`.

    ``linear_system_scaling = "none"``: Ipopt would otherwise scale an MA27 system with
    HSL's MC19, which the library does not provide (MUMPS runs unscaled by Ipopt too).

    Raises:
        planner.ocp.compiling.CompileError: If the library cannot be compiled.
    """
    return {
        "ipopt.linear_solver": "ma27",
        "ipopt.hsllib": str(ldl_library(cache_dir)),
        "ipopt.linear_system_scaling": "none",
    }
