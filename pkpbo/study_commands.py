r"""``pkpbo study``: the commands of a study of many passengers
(:mod:`pkpbo.participant_study`), and the session method option they share with
``pkpbo session new``. Standard library only until a command runs."""

from __future__ import annotations

import argparse
from collections.abc import Callable
from pathlib import Path

from botorch_pkpbo.methods import DEFAULT_METHOD, METHOD_ALIASES, METHODS, POPULATION_METHOD, PUBLIC_METHODS

#: The public methods a session with a prior runs.
PRIOR_METHODS = tuple(m for m in PUBLIC_METHODS if m in METHODS)
METHOD_HELP = (
    f"prior-informed method: {', '.join(PRIOR_METHODS)} (default {DEFAULT_METHOD}; pk_pbo_paper is the paper's)"
)


def session_method(name: str) -> str:
    r"""``--method``'s type: a named method (public, or a candidate measured before)."""
    if name not in METHODS and name not in METHOD_ALIASES:
        raise argparse.ArgumentTypeError(
            f"unknown method {name!r}: choose {', '.join(PRIOR_METHODS)} "
            "(the candidates measured before: docs/research.rst)"
        )
    return name


def add_ride_options(p: argparse.ArgumentParser) -> None:
    r"""``--track`` and ``--step``: the planner of a session's rides."""
    p.add_argument("--track", help="centreline CSV of the rides (default: built-in course)")
    p.add_argument("--step", type=float, default=5.0, help="planner step of the rides in m")


def cmd_study_new(args) -> int:
    from pkpbo.participant_study import create_study
    from pkpbo.pipeline import PlannerSpec

    spec = PlannerSpec.from_user(args.track, args.step)  # fail now, not at the first ride
    method = args.method or (POPULATION_METHOD if args.earlier_passengers else DEFAULT_METHOD)
    create_study(args.folder, args.prior, method, args.seed, spec.asdict(), args.earlier_passengers)
    print(
        f"created study {args.folder} ({method}, prior copied to {args.folder / 'prior.npz'}); "
        f"next: pkpbo study add {args.folder}"
    )
    return 0


def cmd_study_add(args) -> int:
    from pkpbo.participant_study import add_passenger, passenger_page

    passenger, path = add_passenger(args.folder)
    page = passenger_page(args.folder, passenger)
    print(f"passenger {passenger}: session {path}")
    if args.host is None:
        print(f"  page: {page} on `pkpbo serve {args.folder}` (its own token)")
    else:
        from pkpbo.web.app import base_url, is_loopback, print_qr_code, served_names

        address = base_url(served_names(args.host)[1], args.port) + page
        print(f"  page: {address} once `pkpbo serve {args.folder} --host {args.host} --port {args.port}` runs")
        if not is_loopback(args.host):
            print_qr_code(address)
    print(f"  or alone: pkpbo session ask {path}")
    return 0


def cmd_study_status(args) -> int:
    from pkpbo.participant_study import status_lines

    print("\n".join(status_lines(args.folder)))
    return 0


def cmd_study_export(args) -> int:
    from pkpbo.participant_study import export_study

    csv, parquet = export_study(args.folder, args.out)
    print(f"wrote {csv} and {parquet}")
    return 0


def add_study_commands(sub, command: Callable, group: Callable) -> None:
    r"""``pkpbo study new | add | status | export`` on the top parser's subcommands."""
    study = group(sub, "study", "a study of many passengers: one prior, one durable session per passenger")
    p = command(study, "new", cmd_study_new, "create a study folder", "pkpbo study new drivers --prior prior.npz")
    p.add_argument("folder", type=Path)
    p.add_argument("--prior", type=Path, required=True, help="prior file from `pkpbo prior build` (copied in)")
    p.add_argument(
        "--method",
        type=session_method,
        default=None,
        help=f"{METHOD_HELP}; with --earlier-passengers the default is {POPULATION_METHOD}",
    )
    p.add_argument("--seed", type=int, default=0, help="the study's seed; passenger k's sessions use seed + k")
    p.add_argument(
        "--earlier-passengers",
        action="store_true",
        help="each new passenger's model also weighs the answers of the passengers added before "
        "(needs a rank-weighted --method: pk_pbo_population_handover, the default then, pk_pbo_population, "
        "pk_pbo_rank, pk_pbo_trust)",
    )
    add_ride_options(p)
    p = command(
        study, "add", cmd_study_add, "add a passenger (an anonymous id and a session)", "pkpbo study add drivers"
    )
    p.add_argument("folder", type=Path)
    p.add_argument(
        "--host",
        help="print the page's full address for `pkpbo serve STUDY --host HOST` (and a QR code beyond loopback)",
    )
    p.add_argument("--port", type=int, default=8000, help="the port of that server (default 8000)")
    p = command(
        study,
        "status",
        cmd_study_status,
        "every passenger's answers, pending pair and recommendation",
        "pkpbo study status drivers",
    )
    p.add_argument("folder", type=Path)
    p = command(
        study,
        "export",
        cmd_study_export,
        "every answer of every passenger as one table (CSV and Parquet)",
        "pkpbo study export drivers --out drivers-answers",
    )
    p.add_argument("folder", type=Path)
    p.add_argument("--out", type=Path, required=True, help="path without suffix: <out>.csv and <out>.parquet")
