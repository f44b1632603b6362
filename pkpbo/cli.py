r"""``pkpbo``: trajectory banks, priors, passenger sessions and the paper's experiment.

Every command has ``--help`` with an example. Errors a user can fix print one line
(``pkpbo: error: ...``) and exit with status 2; no traceback.
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
import warnings
from pathlib import Path

from botorch_pkpbo.methods import DEFAULT_METHOD  # stdlib only: the heavy imports wait for the command
from botorch_pkpbo.names import LINKS, PAIR_STRATEGIES, WINNERS
from pkpbo.defaults import DEFAULT_CACHE, HelpFormatter, MissingExtraError, plain_text, require_extra
from pkpbo.study_commands import METHOD_HELP, add_ride_options, add_study_commands, session_method


def user_errors() -> tuple[type[BaseException], ...]:
    r"""The errors a user can fix, reported in one line (imported with the command's modules)."""
    from botorch_pkpbo.session import SessionError
    from botorch_pkpbo.settings import SettingsError
    from planner import PlannerError, TrackError
    from planner.drivers.laps import LapDataError

    return (
        SessionError,
        SettingsError,
        TrackError,
        LapDataError,
        PlannerError,
        MissingExtraError,
        ValueError,
        FileNotFoundError,
    )


def all_dims():
    r"""All five weights free (the bank and prior commands' grid)."""
    from pkpbo.pipeline import ThetaSpace
    from planner import DEFAULT_THETA_BOUNDS

    return ThetaSpace(range(DEFAULT_THETA_BOUNDS.shape[1]), fixed_value=0.0)


class UserError(Exception):
    r"""A mistake on the command line, reported in one line."""


def _grid_bank(args, spec, track):
    from pkpbo.pipeline import dask_executor, grid_bank

    with dask_executor(args.scheduler) as executor:
        bank, points = grid_bank(
            spec,
            all_dims(),
            args.grid,
            args.cache,
            workers=args.workers,
            executor=executor,
            track=track,
            warm_start=args.warm_start,
        )
    return bank, points


# ------------------------------------------------------------------ commands
def cmd_bank_build(args) -> int:
    from pkpbo.pipeline import PlannerSpec

    spec = PlannerSpec.from_user(args.track, args.step)
    bank, points = _grid_bank(args, spec, spec.load_track())
    summary = bank.summary(points)
    failed = int((~summary.success).sum())
    print(
        f"bank {bank.folder}: {len(points)} thetas, {failed} failed, "
        f"median lap time {summary.lap_time_s.median():.1f} s"
    )
    return 0


def cmd_prior_build(args) -> int:
    from pkpbo.pipeline import PlannerSpec, demonstration_laps, prior_from_laps

    spec = PlannerSpec.from_user(args.track, args.step)
    track = spec.load_track()
    laps = demonstration_laps(track, args.laps, seed=args.seed)  # checked before the bank is solved
    source = "synthetic laps" if args.laps is None else str(args.laps)
    styles = args.styles.split(",") if args.styles else None
    bank, _ = _grid_bank(args, spec, track)
    prior, model = prior_from_laps(laps, styles, bank, all_dims(), args.grid, args.pairs, args.strategy)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    prior.save(args.out)
    print(
        f"prior {args.out}: {len(prior.comparisons)} comparisons among {len(prior.datapoints)} grid points "
        f"({args.strategy}); driver model of {', '.join(model.styles)} from {source}"
    )
    return 0


def cmd_session_new(args) -> int:
    from botorch_pkpbo.session import PreferenceSession
    from botorch_pkpbo.settings import PBOSettings
    from pkpbo.pipeline import PlannerSpec
    from planner import DEFAULT_THETA_BOUNDS

    spec = PlannerSpec.from_user(args.track, args.step)  # fail now, not at the first ride
    overrides = {"seed": args.seed, "link": args.link, **({} if args.beta is None else {"beta": args.beta})}
    settings = PBOSettings.for_method(args.method, DEFAULT_THETA_BOUNDS, **overrides)
    session = PreferenceSession.create(
        args.file,
        prior=args.prior,
        settings=settings,
        metadata={"planner": spec.asdict(), "method": args.method if args.prior else "standard_pbo"},
    )
    kind = f"prior-informed, {args.method}" if args.prior else "standard"
    print(
        f"created {args.file} ({kind} PBO, beta {settings.beta}, seed {args.seed}); "
        f"next: pkpbo session ask {args.file} (or pkpbo serve {args.file} for the browser pages)"
    )
    session.close()
    return 0


def cmd_session_ask(args) -> int:
    from botorch_pkpbo.session import PreferenceSession
    from pkpbo.rides import ride_report, session_planner, write_pair
    from planner import PlannerError

    with PreferenceSession.open(args.file) as session:
        print(f"fitting the model to {session.n_answers} answer(s) and choosing the next pair ...", file=sys.stderr)
        theta_a, theta_b = session.ask()
        track, planner = session_planner(session)
        try:
            laps = {"a": planner.solve(theta_a), "b": planner.solve(theta_b)}
        except PlannerError as exc:
            raise UserError(
                f"{exc}. The pair stays pending: skip it with `pkpbo session answer {args.file} none`."
            ) from exc
        folder = args.out or args.file.parent / f"{args.file.stem}-rides" / f"query{session.n_answers + 1:03d}"
        png = write_pair(folder, track, laps)
        print(ride_report("a", theta_a, laps["a"]))
        print(ride_report("b", theta_b, laps["b"]))
        print(f"plots: {png}; trajectories: {folder / 'ride_a.csv'}, {folder / 'ride_b.csv'}")
        print(f"after both rides: pkpbo session answer {args.file} a|b|none")
    return 0


def cmd_session_answer(args) -> int:
    if args.simulate:
        return _answer_simulated(args)
    from botorch_pkpbo.session.recorder import AnswerRecorder  # stdlib only: the answer is saved at once

    with AnswerRecorder.open(args.file) as recorder:
        pair_id = recorder.pending_id()
        if pair_id is None:
            raise UserError(f"no pending pair in {args.file}; run: pkpbo session ask {args.file}")
        recorded, answers, _ = recorder.answer(pair_id, args.winner)
    if not recorded:
        raise UserError(
            "this pair was already answered (or undone) by another process; nothing was recorded. Ask again."
        )
    print(f"recorded answer {args.winner!r} ({answers} answer(s) so far)")
    return 0


def _answer_simulated(args) -> int:
    from botorch_pkpbo.session import PreferenceSession

    with PreferenceSession.open(args.file) as session:
        if session.pending is None:
            raise UserError(f"no pending pair in {args.file}; run: pkpbo session ask {args.file}")
        winner = _simulated_answer(session, args.simulate)
        print(f"simulated passenger ({args.simulate}, synthetic) prefers ride {winner}")
        session.tell(winner)
        print(f"recorded answer {winner!r} ({session.n_answers} answer(s) so far)")
    return 0


def _simulated_answer(session, style: str) -> str:
    from pkpbo.rides import session_planner
    from planner.drivers.decision_makers import SimulatedPassenger
    from planner.drivers.demonstrations import STYLES, synthetic_laps
    from planner.drivers.driver_model import DriverModel

    if style not in STYLES:
        raise UserError(f"unknown style {style!r}; choose from {', '.join(STYLES)}.")
    track, planner = session_planner(session)
    model = DriverModel.fit(synthetic_laps(track, styles=[style]))
    passenger = SimulatedPassenger(model, planner.solve)
    theta_a, theta_b = session.pending
    return "a" if passenger.prefer(theta_a, theta_b) else "b"


def cmd_session_undo(args) -> int:
    from botorch_pkpbo.session import PreferenceSession

    with PreferenceSession.open(args.file) as session:
        session.undo()
        print(f"withdrew the last answer ({session.n_answers} answer(s) remain)")
    return 0


def cmd_session_status(args) -> int:
    from pkpbo.status import status_lines

    print("\n".join(status_lines(Path(args.file))))
    return 0


def cmd_session_best(args) -> int:
    from botorch_pkpbo.session import PreferenceSession

    with PreferenceSession.open(args.file) as session:
        theta, value = session.best()
        print(json.dumps({"theta": theta.tolist(), "posterior_mean": value, "answers": session.n_answers}))
    return 0


def cmd_session_export(args) -> int:
    if args.out.exists() and not args.out.is_dir():
        raise UserError(f"--out {args.out} is a file; export writes a folder (learned_theta.json, history.csv).")
    from botorch_pkpbo.session import PreferenceSession
    from pkpbo.rides import export_files

    with PreferenceSession.open(args.file) as session:
        args.out.mkdir(parents=True, exist_ok=True)
        for name, content in export_files(session).items():
            (args.out / name).write_bytes(content)
        print(f"wrote {args.out / 'learned_theta.json'} and {args.out / 'history.csv'}")
    return 0


def cmd_serve(args) -> int:
    require_extra("starlette", "web", "pkpbo serve")
    require_extra("uvicorn", "web", "pkpbo serve")
    from pkpbo.participant_study import CONFIG_FILE

    if args.file.is_dir() and (args.file / CONFIG_FILE).is_file():
        if args.token:
            raise UserError("a study's pages have a token each (tokens.json): --token is for one session file.")
        from pkpbo.web.study_app import serve_study

        serve_study(
            args.file, host=args.host, port=args.port, precompute=not args.no_precompute, slots=args.compute_slots
        )
        return 0
    if args.compute_slots is not None:
        raise UserError("--compute-slots shares the compute among a study's passengers; serve a study folder.")
    from pkpbo.web.app import serve

    serve(str(args.file), host=args.host, port=args.port, token=args.token, precompute=not args.no_precompute)
    return 0


def cmd_experiment(args) -> int:
    from pkpbo.simulation.options import experiment_parser

    experiment_parser().parse_args(args.rest)  # --help and mistakes answered before torch is imported
    from pkpbo.simulation.experiment import main as experiment

    experiment(args.rest)
    return 0


def cmd_scorecard(args) -> int:
    from pkpbo.simulation.options import scorecard_parser

    scorecard_parser().parse_args(args.rest)  # --help and mistakes answered before torch is imported
    from pkpbo.simulation.scorecard import main as scorecard

    scorecard(args.rest)
    return 0


def cmd_demo(args) -> int:
    from pkpbo.simulation.experiment import main as experiment

    output = ["--output", str(args.output)] if args.output else []
    # the command as it runs after the README's set-up, from the repository
    experiment(["--quick", *output], prog="pkpbo demo", command=" ".join([".venv/bin/pkpbo demo", *output]))
    return 0


# -------------------------------------------------------------------- parser
def _bank_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--track", help="centreline CSV (x_m,y_m,w_tr_right_m,w_tr_left_m); default: built-in course")
    p.add_argument("--step", type=float, default=5.0, help="planner step in m (default 5)")
    p.add_argument("--grid", type=int, default=5, help="grid points per theta dimension (default 5)")
    p.add_argument("--workers", type=int, default=None, help="local worker processes (default: all cores)")
    p.add_argument("--scheduler", help="dask.distributed scheduler address, e.g. tcp://10.0.0.5:8786")
    p.add_argument("--cache", type=Path, default=DEFAULT_CACHE, help="cache folder (default ./pkpbo-cache)")
    p.add_argument(
        "--warm-start",
        action="store_true",
        help="solve the grid's lines as warm-start chains (faster; a bank of its own, "
        "whose laps differ slightly from cold ones)",
    )


def _group(sub, name: str, help_: str) -> argparse._SubParsersAction:
    r"""A command group such as ``pkpbo session``, its subcommands required."""
    group = sub.add_parser(name, help=help_, description=help_, formatter_class=HelpFormatter)
    return group.add_subparsers(dest=f"{name}_command", required=True)


def parser() -> argparse.ArgumentParser:
    top = argparse.ArgumentParser(
        prog="pkpbo",
        description=plain_text(__doc__.split("\n\n")[0]),
        epilog="example: pkpbo session new alice.pkpbo --prior prior.npz",
        formatter_class=HelpFormatter,
    )
    sub = top.add_subparsers(dest="command", required=True)

    def command(group, name, func, help_, example):
        p = group.add_parser(
            name, help=help_, description=help_, epilog=f"example: {example}", formatter_class=HelpFormatter
        )
        p.set_defaults(func=func)
        return p

    bank = _group(sub, "bank", "trajectory banks")
    _bank_options(
        command(
            bank,
            "build",
            cmd_bank_build,
            "solve the theta grid (resumable, cached)",
            "pkpbo bank build --grid 5 --workers 2",
        )
    )
    prior = _group(sub, "prior", "prior comparisons")
    p = command(
        prior,
        "build",
        cmd_prior_build,
        "driver model + virtual DM + prior comparisons",
        "pkpbo prior build --out prior.npz --styles relaxed,smooth,sporty,racing",
    )
    _bank_options(p)
    p.add_argument("--out", type=Path, required=True, help="prior file to write (.npz)")
    p.add_argument("--laps", type=Path, help="laps file (CSV/Parquet: lap,style,s,v); default: synthetic laps")
    p.add_argument("--styles", help="comma-separated styles for the driver model (default: all)")
    p.add_argument("--pairs", type=int, default=None, help="number of comparisons (default 3^5 = 243)")
    p.add_argument(
        "--strategy",
        default="largest_difference",
        choices=PAIR_STRATEGIES,
        help="how the compared grid pairs are chosen",
    )
    p.add_argument("--seed", type=int, default=0, help="seed of the synthetic laps")

    session = _group(sub, "session", "passenger sessions")
    p = command(
        session, "new", cmd_session_new, "create a session file", "pkpbo session new alice.pkpbo --prior prior.npz"
    )
    p.add_argument("file", type=Path)
    p.add_argument("--prior", type=Path, help="prior file from `pkpbo prior build` (default: standard PBO)")
    p.add_argument(
        "--method",
        type=session_method,
        default=DEFAULT_METHOD,
        help=METHOD_HELP + "; without --prior the session is standard PBO",
    )
    p.add_argument("--beta", type=float, default=None, help="sigma_sim / sigma (default: the method's, 10)")
    p.add_argument(
        "--link",
        choices=LINKS,
        default="probit",
        help="likelihood link of the comparisons (default probit, the paper's; logit: Bradley-Terry)",
    )
    p.add_argument("--seed", type=int, default=0, help="seed of the first pair, the fits and the acquisition")
    add_ride_options(p)
    p = command(
        session, "ask", cmd_session_ask, "next pair: numbers, PNG and trajectories", "pkpbo session ask alice.pkpbo"
    )
    p.add_argument("file", type=Path)
    p.add_argument("--out", type=Path, help="folder for pair.png and ride_a/b.csv")
    p = command(
        session,
        "answer",
        cmd_session_answer,
        "record which ride the passenger preferred",
        "pkpbo session answer alice.pkpbo b",
    )
    p.add_argument("file", type=Path)
    p.add_argument("winner", nargs="?", choices=WINNERS, default=None)
    p.add_argument("--simulate", metavar="STYLE", help="let a simulated passenger of a synthetic style answer")
    for name, func, help_ in (
        ("undo", cmd_session_undo, "withdraw the last answer"),
        ("status", cmd_session_status, "answers so far, the pending pair and the recommended theta"),
        ("best", cmd_session_best, "theta maximizing the posterior mean"),
    ):
        command(session, name, func, help_, f"pkpbo session {name} alice.pkpbo").add_argument("file", type=Path)
    p = command(
        session,
        "export",
        cmd_session_export,
        "write the learned theta and the history",
        "pkpbo session export alice.pkpbo --out alice-result",
    )
    p.add_argument("file", type=Path)
    p.add_argument("--out", type=Path, required=True, help="folder to write learned_theta.json and history.csv into")

    add_study_commands(sub, command, _group)

    p = command(
        sub,
        "serve",
        cmd_serve,
        "serve a session (or a study: every passenger's page and an overview) to the browser",
        "pkpbo serve alice.pkpbo --port 8000  |  pkpbo serve drivers",
    )
    p.add_argument("file", type=Path, help="a session file, or a study folder (pkpbo study new)")
    p.add_argument(
        "--host",
        default="127.0.0.1",
        help="interface to listen on (default 127.0.0.1; any other needs a token, generated if not given)",
    )
    p.add_argument("--port", type=int, default=8000, help="port to listen on")
    p.add_argument("--token", help="required as Authorization: Bearer TOKEN on every request")
    p.add_argument(
        "--no-precompute",
        action="store_true",
        help="plan the next pair only after the answer (default: precompute it for either answer "
        "while the passenger rides)",
    )
    p.add_argument(
        "--compute-slots",
        type=int,
        default=None,
        help="a study: fits and ride plans of all passengers at once, at most (default: the cores, at most 2; "
        "0: no limit)",
    )

    p = command(
        sub, "experiment", cmd_experiment, "the paper's simulation study (see its --help)", "pkpbo experiment --quick"
    )
    p.add_argument("rest", nargs=argparse.REMAINDER)
    p = command(
        sub,
        "scorecard",
        cmd_scorecard,
        "all leave-one-out passengers + misleading prior, noise-free and noisy (see its --help)",
        "pkpbo scorecard --trials 5 --workers 2",
    )
    p.add_argument("rest", nargs=argparse.REMAINDER)
    p = command(sub, "demo", cmd_demo, "the end-to-end demo (quick experiment)", "pkpbo demo")
    p.add_argument("--output", type=Path, help="results folder (default results/paper_experiment-quick)")
    return top


def command_paths(top: argparse.ArgumentParser | None = None) -> list[list[str]]:
    r"""Every command of the parser as the words that name it, e.g. ``["session", "ask"]``
    (``[]`` is ``pkpbo`` itself): what ``--help`` can be asked of."""
    top = top or parser()
    paths: list[list[str]] = [[]]
    for action in top._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, sub in action.choices.items():
                paths += [[name, *rest] for rest in command_paths(sub)]
    return paths


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    top = parser()
    if argv and argv[0] in ("experiment", "scorecard") and len(argv) > 1:
        # these commands parse their own options, --help too (argparse's REMAINDER drops leading options)
        args = top.parse_args(argv[:1])
        args.rest = argv[1:]
    else:
        args = top.parse_args(argv)
    if (
        args.command == "session"
        and args.session_command == "answer"
        and (args.winner is None) == (args.simulate is None)
    ):
        print("pkpbo: error: give the winner (a, b or none) or --simulate STYLE, not both or neither.", file=sys.stderr)
        return 2
    logging.basicConfig(level=logging.WARNING, format="pkpbo: %(message)s")
    try:
        with warnings.catch_warnings():
            # GPyTorch's jitter retries are expected in these fits; a user cannot act on them.
            warnings.filterwarnings("ignore", module="linear_operator")
            return args.func(args)
    except Exception as exc:
        if not isinstance(exc, (UserError, *user_errors())):
            raise
        print(f"pkpbo: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
