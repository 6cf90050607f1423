"""The ``palpate`` command."""

from __future__ import annotations

import argparse
import contextlib
import signal
import sys
import time
from pathlib import Path

from palpate.adaptation import CONFIDENCES, FORWARD_MODELS, STRATEGIES
from palpate.exploration import PAPER_THRESHOLDS, REPOSITION
from palpate.models import LIKELIHOODS
from palpate.world import OBJECTS

__all__ = ["main"]


def _dataset_simulate(args) -> None:
    from palpate.io import datasets

    out = Path(args.out)
    for split in datasets.SPLITS:
        start = time.perf_counter()
        ds = datasets.simulate(split, args.seed)
        path = datasets.save(ds, out / f"{split}.nc")
        print(f"wrote {path} ({time.perf_counter() - start:.1f} s)")


# the classes a collection records (the tests collect a smaller space)
COLLECTED = None


def _dataset_collect(args) -> None:
    import shutil

    from palpate.io import datasets
    from palpate.io.collection import Journal, collect, collection_plan
    from palpate.models.classes import ClassSpace
    from palpate.world import Circle, Workspace

    out = Path(args.out)
    if out.exists() or out.is_symlink():
        raise FileExistsError(f"{out} exists; choose another --out")
    skin = _checked_rig(args)
    if not args.radius > 0:
        raise ValueError(f"--radius must be > 0, got {args.radius}")
    stimulus, classes = Circle(*args.centre, args.radius), COLLECTED or ClassSpace()
    plan = collection_plan(stimulus, classes).reshape(-1, 2)
    for xy in plan:  # the whole plan, before a journal or a rig
        Workspace().check(*xy)
    rig = (f"simulated (seed {args.seed}, faults {args.faults:g})" if args.simulate else
           f"rcx {args.rcx}, CAN {args.interface}:{args.channel}")  # fmt: skip
    settings = {"stimulus": repr(stimulus), "classes": repr(classes), "rig": rig,
                "skin": list(skin)}  # fmt: skip
    journal = Journal(out.with_name(out.name + ".journal"), settings, resume=args.resume)
    done = len(journal.taps)
    if done:
        print(f"resuming after {done} of {len(plan)} taps", flush=True)
    args.start = [float(v) for v in plan[min(done, len(plan) - 1)]]
    try:
        with _sigterm_interrupts(), _rig(args, skin, stimulus=stimulus, first_tap=done) as rig_:
            ds = collect(rig_, stimulus, classes, journal=journal, progress=not args.quiet,
                         attrs={"platform": rig, "skin": repr(skin)})  # fmt: skip
    finally:
        journal.close()
    datasets.save(ds, out, classes)
    shutil.rmtree(journal.directory)
    print(f"wrote {out} ({len(plan)} taps)")


def _dataset_info(args) -> None:
    from palpate.io import datasets

    print(datasets.describe(datasets.load(args.path)))


def _dataset_plot(args) -> None:
    from palpate.analysis.figures import plot_taxel_pressures
    from palpate.io import datasets

    fig = plot_taxel_pressures(datasets.load(args.path), args.orientations)
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=120)
    print(f"wrote {out}")


def _likelihood_compare(args) -> None:
    from palpate.analysis.likelihoods import compare_likelihoods, write_comparison
    from palpate.io import datasets
    from palpate.models import likelihood_named

    likelihoods = [likelihood_named(name) for name in args.likelihoods]  # checked before work
    train, test = (datasets.load(path) if path else datasets.default(split)
                   for path, split in ((args.train, "train"), (args.test, "test")))  # fmt: skip
    table = compare_likelihoods(train, test, likelihoods, progress=not args.quiet)
    print(table.to_string(float_format=lambda x: f"{x:.3f}"))
    for path in write_comparison(table, args.out):
        print(f"wrote {path}")


def _reproduce(args) -> None:
    from palpate.analysis.reproduce import reproduce

    start = time.perf_counter()
    results, index = reproduce(
        args.out, likelihood=args.likelihood, forward=args.forward, confidence=args.confidence,
        prior=args.prior,
        strategies=[name for arg in args.strategies for name in arg.split(",") if name],
        thresholds=args.thresholds, runs=args.runs, decisions=args.decisions, object=args.object,
        environment=args.environment, reposition=args.reposition,
        compare=args.compare_likelihoods, seed=args.seed, bayes_runs=args.bayes_runs,
        command=_command(), progress=not args.quiet,
    )  # fmt: skip
    _print_summary(results)
    print(f"wrote {index} and results.nc ({time.perf_counter() - start:.0f} s)")


def _command() -> str:
    return "palpate " + " ".join(sys.argv[1:])


def _calibrate(args) -> None:
    from palpate.analysis.calibration import calibrate, write_calibration

    found = calibrate(n_design=args.design, n_polish=args.polish, runs=args.runs,
                      decisions=args.decisions, seed=args.seed,
                      progress=not args.quiet)  # fmt: skip
    index = write_calibration(found, args.out, runs=args.runs, decisions=args.decisions,
                              seed=args.seed, command=_command())  # fmt: skip
    print(found.parameters.drop(columns="reason").to_string(index=False))
    print(found.anchors.to_string(index=False))
    print(f"wrote {index}")


def _print_summary(results) -> None:
    import numpy as np

    columns = ["angle_error_deg", "position_error_mm", "taps", "alpha"]
    summary = results[columns].mean(("run", "decision"))
    picked = sorted({results.threshold.values[np.argmin(np.abs(results.threshold.values - t))]
                     for t in (0.0, 0.5, 0.99)})  # fmt: skip
    print(summary.sel(threshold=picked).to_dataframe().round(3).to_string())


def _report(args) -> None:
    import pandas as pd

    from palpate.analysis.report import write_report
    from palpate.io.results import load_results
    from palpate.world import object_named

    if Path(args.results).is_dir():  # a sweep's directory
        from palpate.sweeps import load_sweep, write_sweep_report

        print(f"wrote {write_sweep_report(load_sweep(Path(args.results) / 'sweep.nc'), args.out)}")
        return
    results = load_results(args.results)
    name = results.attrs.get("object")
    table = Path(args.results).with_name("likelihoods.csv")
    likelihoods = pd.read_csv(table, index_col=0) if table.exists() else None
    index = write_report(results, args.out, contour=object_named(name) if name else None,
                         likelihoods=likelihoods, command=_command(),
                         bayes_runs=args.bayes_runs)  # fmt: skip
    print(f"wrote {index}")


def _fitted(name: str, params_path: str | None):
    """The likelihood ``name`` and its parameters: from ``params_path`` (written by ``palpate
    likelihood fit``) if given, else fitted to the built-in training set."""
    from palpate.io import datasets
    from palpate.models import likelihood_named
    from palpate.models.params import load_params

    if params_path is None:
        likelihood = likelihood_named(name)
        return likelihood, likelihood.fit(datasets.default("train"))
    likelihood, params = load_params(params_path)
    if likelihood.name != likelihood_named(name).name:
        raise ValueError(f"{params_path} holds {likelihood.name} parameters, not {name}")
    return likelihood, params


def _likelihood_fit(args) -> None:
    from palpate.io import datasets
    from palpate.models import likelihood_named
    from palpate.models.params import save_params

    likelihood = likelihood_named(args.likelihood)
    train = datasets.load(args.train) if args.train else datasets.default("train")
    print(f"wrote {save_params(args.out, likelihood, likelihood.fit(train))}")


def _perception(config: dict):
    from palpate.adaptation import strategy_named
    from palpate.io.live import LivePerception
    from palpate.models.params import load_prior
    from palpate.world import object_named

    likelihood, params = _fitted(config["likelihood"], config["params"])
    prior = config.get("prior")
    strategy = strategy_named(config["strategy"], config["forward"], config["confidence"],
                              None if prior is None else load_prior(prior))  # fmt: skip
    perception = LivePerception(likelihood, params, strategy, threshold=config["threshold"],
                                max_taps=config["max_taps"],
                                contour=object_named(config.get("object", "circle")))  # fmt: skip
    perception.warm_up()
    return perception


def _print_decision(decision, truth=None) -> None:
    line = (f"decision {decision.index:3d}: edge at {decision.angle_deg:5.1f} deg, "
            f"{decision.position_mm:4.1f} mm, {decision.taps} tap{'s' * (decision.taps > 1)}"
            f"{'' if decision.decided else ' (max taps)'}")  # fmt: skip
    if truth is not None:
        line += f", true {truth:5.1f} deg"
    if decision.latency_ms == decision.latency_ms:  # not NaN
        line += f", {decision.latency_ms:.1f} ms"
    print(line, flush=True)


@contextlib.contextmanager
def _sigterm_interrupts():
    """SIGTERM raises KeyboardInterrupt meanwhile, so a kill stops the rig as Ctrl-C does. Python
    drops an exception raised where it cannot propagate (in a finaliser the collector runs, say):
    the context's value, called between steps, raises it again."""
    caught = []

    def interrupt(signum, frame):
        caught.append(f"signal {signal.Signals(signum).name}")
        raise KeyboardInterrupt(caught[0])

    def check():
        if caught:
            raise KeyboardInterrupt(caught[0])

    previous = signal.signal(signal.SIGTERM, interrupt)
    try:
        yield check
    finally:
        signal.signal(signal.SIGTERM, previous)


def _checked_rig(args):
    """The skin id of the rig arguments (`_add_rig_arguments`), once they are all valid."""
    from palpate.io.can import SkinId
    from palpate.io.rig import MAX_FAULT_RATE

    if not args.simulate and not (args.interface and args.channel and args.rcx):
        raise ValueError("the real rig needs --interface, --channel and --rcx; or use --simulate")
    skin = SkinId(args.board, args.triangle)
    if not 0 <= args.faults <= MAX_FAULT_RATE:
        raise ValueError(f"--faults must be in [0, {MAX_FAULT_RATE}], got {args.faults}")
    return skin


def _live(args) -> None:
    from palpate.io.live import run_live
    from palpate.io.picture import SessionPicture
    from palpate.io.session import PICTURE, Session
    from palpate.world import object_named
    from palpate.world.protocols import Workspace

    skin = _checked_rig(args)
    if args.decisions < 1:
        raise ValueError(f"--decisions must be >= 1, got {args.decisions}")
    if args.start:
        Workspace().check(*args.start)  # before a session directory is made
    config = {name: getattr(args, name) for name in ("likelihood", "params", "strategy",
              "forward", "confidence", "prior", "threshold", "max_taps", "decisions", "simulate",
              "interface", "channel", "rcx", "faults", "seed", "object", "start")}  # fmt: skip
    config.update(skin=list(skin), command=_command())
    perception = _perception(config)
    directory = Path(args.session or f"sessions/{time.strftime('%Y%m%d-%H%M%S')}")
    session = Session(directory, config)
    print(f"recording the session in {directory}", flush=True)
    try:
        with contextlib.ExitStack() as stack:
            interrupted = stack.enter_context(_sigterm_interrupts())
            picture = None if args.no_picture else stack.enter_context(
                SessionPicture(directory / PICTURE, object_named(args.object)))  # fmt: skip
            rig = stack.enter_context(_rig(args, skin, listeners=[session.frames]))

            def show(decision):
                interrupted()
                stimulus = getattr(rig.axes, "stimulus", None)  # known on the simulated rig
                truth = stimulus and float(stimulus.edge_pose(decision.x_mm, decision.y_mm)[0])
                _print_decision(decision, truth)

            try:
                run_live(rig, perception, n_decisions=args.decisions, session=session,
                         on_decision=show, picture=picture)  # fmt: skip
            except BaseException:
                rig.emergency_stop()  # whatever failed: inference, the disk, an interrupt
                raise
            dropped = {k: v for k, v in rig.sensor.dropped.items() if v}
    except BaseException as error:
        session.close(error)
        raise
    session.close()
    if picture is not None and picture.error is not None:
        print(f"palpate: warning: {PICTURE} was not drawn: {picture.error}", file=sys.stderr)
    print(f"frames dropped: {dropped or 'none'}; wrote {directory}")


@contextlib.contextmanager
def _rig(args, skin, *, listeners=(), stimulus=None, first_tap: int = 0):
    """The rig of the rig arguments, ``listeners`` on its CAN bus: the simulated one
    (``--simulate``: ``stimulus``, else ``--object``, on the table; ``first_tap`` taps taken
    before) or the real one, at ``--start`` if given."""
    import jax

    from palpate.io.rig import real_rig, simulated_rig
    from palpate.world import object_named

    if args.simulate:
        contour = object_named(args.object) if stimulus is None else stimulus
        start = args.start or [float(v) for v in contour.boundary(0.0)]
        with simulated_rig(jax.random.PRNGKey(args.seed), start_mm=start, stimulus=contour,
                           fault_rate=args.faults, seed=args.seed, skin=skin,
                           listeners=listeners, first_tap=first_tap) as rig:  # fmt: skip
            yield rig
        return
    with real_rig(args.rcx, args.interface, args.channel, skin=skin, nxt_port=args.nxt_port,
                  speed=args.speed, listeners=listeners) as rig:  # fmt: skip
        if args.start:
            rig.axes.move_to(*args.start)  # a positioning move, not bound by max_move_mm
        yield rig


def _replay(args) -> None:
    from palpate.io.picture import SessionPicture
    from palpate.io.session import KEPT, kept_file, read_session, replay
    from palpate.world import object_named

    recording = read_session(args.session)
    for problem in recording.problems:
        print(f"palpate: warning: {problem}", file=sys.stderr)
    config = dict(recording.config)
    chosen = ("likelihood", "params", "strategy", "forward", "confidence", "prior", "threshold")
    if args.likelihood not in (None, config["likelihood"]) and args.params is None:
        config["params"] = None  # the recorded parameters are another likelihood's
    for key in KEPT:
        if getattr(args, key) is None:
            config[key] = kept_file(args.session, config, key)
    config.update({name: getattr(args, name) for name in chosen if getattr(args, name) is not None})
    print(f"{len(recording.taps)} taps, {len(recording.decisions)} decisions recorded; the "
          f"session {recording.status or 'was cut short (no end recorded)'}")  # fmt: skip
    picture_path = Path(args.picture or Path(args.session) / "replay.png")
    with SessionPicture(picture_path, object_named(config.get("object", "circle"))) as picture:
        decisions, left = replay(recording, _perception(config), on_decision=_print_decision,
                                 picture=picture)  # fmt: skip
    if picture.error is not None:
        raise RuntimeError(f"{picture_path} was not drawn: {picture.error}")
    same = sum(d.angle_deg == r["angle_deg"] and d.taps == r["taps"]
               for d, r in zip(decisions, recording.decisions, strict=False))  # fmt: skip
    print(f"{len(decisions)} decisions replayed, {same} as recorded; {left} taps left over; "
          f"drew {picture_path}")  # fmt: skip


def _sweep(args) -> None:
    from palpate.sweeps import read_spec, sweep

    spec = read_spec(args.spec)
    if args.workers is not None and (args.workers < 1 or args.scheduler):
        raise ValueError(f"--workers must be >= 1 and is for the local cluster, got {args.workers}")
    client = None
    if args.scheduler:
        from distributed import Client

        client = Client(args.scheduler)
    try:
        combined = sweep(spec, args.out, client=client, workers=args.workers,
                         progress=not args.quiet)  # fmt: skip
    finally:
        if client is not None:
            client.close()
    shape = ", ".join(f"{name}={n}" for name, n in combined.sizes.items())
    print(f"wrote {Path(args.out) / 'sweep.nc'} ({shape})")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="palpate", description="Active and adaptive Bayesian tactile perception."
    )
    commands = parser.add_subparsers(dest="command", required=True)
    for add in (_reproduce_parser, _calibrate_parser, _report_parser, _sweep_parser,
                _live_parser, _replay_parser, _dataset_parser, _likelihood_parser):  # fmt: skip
        add(commands)
    return parser


def _reproduce_parser(commands) -> None:
    from palpate.analysis.reproduce import COMPARED_LIKELIHOODS, ENVIRONMENTS

    p = commands.add_parser(
        "reproduce", help="the paper's contour-following experiment on the simulated dataset"
    )
    _add_monte_carlo_arguments(p, runs=100, per="threshold", out="reports/latest")
    p.add_argument(
        "--thresholds",
        type=float,
        nargs="+",
        default=list(PAPER_THRESHOLDS),
        metavar="BETA",
        help="belief thresholds (0, 0.05, ..., 0.95, 0.99)",
    )
    p.add_argument(
        "--strategies",
        nargs="+",
        default=list(STRATEGIES),
        metavar="NAME",
        help=f"strategies, separated by commas or spaces (all: {','.join(STRATEGIES)})",
    )
    _add_model_arguments(p, defaults=True)
    p.add_argument("--object", default="circle", choices=sorted(OBJECTS))
    p.add_argument(
        "--environment",
        default=ENVIRONMENTS[0],
        choices=ENVIRONMENTS,
        help="recorded test taps (the paper's offline mode) or fresh ones",
    )
    p.add_argument(
        "--reposition",
        default="edge",
        choices=sorted(REPOSITION),
        help="the normal Eq. 10 moves the sensor along: the edge's (the paper's offline circle, "
        "edge) or the perceived angle's (a rig's, perceived)",
    )
    p.add_argument(
        "--compare-likelihoods",
        nargs="*",
        default=list(COMPARED_LIKELIHOODS),
        metavar="NAME",
        help=f"likelihoods compared in the report, by name or as module:Name "
        f"({' '.join(COMPARED_LIKELIHOODS)}; the option alone, with no names: skip)",
    )
    _add_bayes_argument(p)
    p.set_defaults(run=_reproduce)


def _calibrate_parser(commands) -> None:
    p = commands.add_parser(
        "calibrate", help="fit the simulated world's free parameters to the paper's Figure 5"
    )
    p.add_argument("--design", type=int, default=16, help="Sobol design points (16)")
    p.add_argument(
        "--polish", type=int, default=32, help="Nelder-Mead evaluations from the design's best (32)"
    )
    _add_monte_carlo_arguments(p, runs=30, per="world", out="reports/calibration")
    p.set_defaults(run=_calibrate)


def _report_parser(commands) -> None:
    p = commands.add_parser("report", help="rebuild a report from saved results")
    p.add_argument("results", help="a results.nc written by palpate reproduce, or a sweep's "
                   "directory (palpate sweep --out DIR)")  # fmt: skip
    p.add_argument("--out", required=True, help="report directory")
    _add_bayes_argument(p)
    p.set_defaults(run=_report)


def _sweep_parser(commands) -> None:
    p = commands.add_parser("sweep", help="cells of settings crossed by SPEC.toml, on Dask")
    p.add_argument("spec", help="SPEC.toml: [sweep] fixed settings, [axes] lists to cross")
    p.add_argument("--out", required=True, help="directory of cells/, spec.json and sweep.nc")
    p.add_argument("--scheduler", metavar="ADDRESS",
                   help="a Dask scheduler (tcp://host:8786); default: a local cluster")  # fmt: skip
    p.add_argument("--workers", type=int,
                   help="the local cluster's worker processes (default: one a core)")  # fmt: skip
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(run=_sweep)


def _live_parser(commands) -> None:
    p = commands.add_parser(
        "live", help="online perception and contour following on the rig (or --simulate)"
    )
    _add_rig_arguments(p)
    _add_perception_arguments(p, defaults=True)
    p.add_argument("--decisions", type=int, default=36, help="decisions to take (36)")
    p.add_argument("--max-taps", type=int, default=50, help="cap on taps per decision (50)")
    p.add_argument("--session", metavar="DIR", help="where to record (sessions/<time>)")
    p.add_argument("--no-picture", action="store_true",
                   help="keep no path.png (the path and belief after each decision)")  # fmt: skip
    p.add_argument(
        "--object",
        default="circle",
        choices=sorted(OBJECTS),
        help="the object on the table: simulated, and its perimeter sets the step "
        "along the contour (circle)",
    )
    p.add_argument(
        "--start",
        type=float,
        nargs=2,
        metavar=("X_MM", "Y_MM"),
        help="where to start (default: where the rig stands; simulated: the "
        "object's edge at polar angle 0)",
    )
    p.set_defaults(run=_live)


def _add_rig_arguments(parser) -> None:
    """The rig: ``--simulate``, or the real one's buses and ids."""
    rig = parser.add_argument_group("rig")
    rig.add_argument(
        "--simulate",
        action="store_true",
        help="a simulated fingertip on a virtual bus, simulated axes",
    )
    rig.add_argument("--interface", help="the fingertip's python-can interface (socketcan...)")
    rig.add_argument("--channel", help="its channel (can0, ...)")
    rig.add_argument("--rcx", metavar="URL", help="serial port of the RCX controller")
    rig.add_argument("--speed", type=int, default=20, help="RCX speed, %% of its top (20)")
    rig.add_argument(
        "--nxt-port", default="A", choices=["A", "B", "C"], help="NXT motor port of the tapper (A)"
    )
    rig.add_argument("--board", type=int, default=14, help="skin board id (14)")
    rig.add_argument("--triangle", type=int, default=0, help="skin triangle id (0)")
    rig.add_argument(
        "--faults",
        type=float,
        default=0.0,
        metavar="RATE",
        help="--simulate: fraction of frames spoilt on purpose (0)",
    )
    rig.add_argument("--seed", type=int, default=0, help="--simulate: seed of the taps (0)")


def _replay_parser(commands) -> None:
    p = commands.add_parser("replay", help="rerun online inference on a recorded session")
    p.add_argument("session", help="a session directory written by palpate live")
    p.add_argument("--picture", metavar="PNG",
                   help="the replayed path and belief (default SESSION/replay.png)")  # fmt: skip
    _add_perception_arguments(p, defaults=False)
    p.set_defaults(run=_replay)


def _dataset_parser(commands) -> None:
    dataset = commands.add_parser("dataset", help="simulate, inspect and plot tap datasets")
    actions = dataset.add_subparsers(dest="action", required=True)
    p = actions.add_parser("simulate", help="collect train.nc and test.nc, simulated")
    p.add_argument("--out", required=True, help="directory to write train.nc and test.nc")
    p.add_argument("--seed", type=int, default=0, help="seed of the noise (default 0)")
    p.set_defaults(run=_dataset_simulate)
    p = actions.add_parser("collect", help="collect a dataset on the rig (section 3.3), "
                           "resumable; or --simulate")  # fmt: skip
    p.add_argument("--out", required=True, help="dataset file to write (.nc)")
    p.add_argument("--resume", action="store_true",
                   help="go on with the collection a kill stopped (OUT.journal)")  # fmt: skip
    p.add_argument("--centre", type=float, nargs=2, default=[325.0, 150.0],
                   metavar=("X_MM", "Y_MM"),
                   help="the circle's centre on the table (325 150)")  # fmt: skip
    p.add_argument("--radius", type=float, default=40.0, help="the circle's radius, mm (40)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    _add_rig_arguments(p)
    p.set_defaults(run=_dataset_collect, object="circle", start=None)
    p = actions.add_parser("info", help="summarise a dataset file")
    p.add_argument("path")
    p.set_defaults(run=_dataset_info)
    p = actions.add_parser("plot", help="taxel pressures along the band (paper's Figure 3)")
    p.add_argument("path")
    p.add_argument("--out", required=True, help="PNG file to write")
    p.add_argument(
        "--orientations",
        type=float,
        nargs="+",
        default=[0.0, 80.0, 160.0],
        metavar="DEG",
        help="orientations to draw (default 0 80 160)",
    )
    p.set_defaults(run=_dataset_plot)


def _likelihood_parser(commands) -> None:
    likelihood = commands.add_parser("likelihood", help="fit and compare likelihoods")
    actions = likelihood.add_subparsers(dest="action", required=True)
    p = actions.add_parser("compare", help="held-out log-likelihood and one-tap errors")
    p.add_argument("--train", help="training dataset (.nc; default: the built-in one)")
    p.add_argument("--test", help="test dataset (.nc; default: the built-in one)")
    p.add_argument(
        "--likelihoods",
        "--likelihood",
        nargs="+",
        default=list(LIKELIHOODS),
        metavar="NAME",
        help="likelihoods to compare, by name or as module:Name (default: "
        f"{' '.join(LIKELIHOODS)})",
    )
    p.add_argument("--out", default=".", help="directory for likelihoods.csv and .json")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(run=_likelihood_compare)
    p = actions.add_parser("fit", help="fit a likelihood and save its parameters (.npz)")
    _add_likelihood_argument(p, "histogram", " (histogram)")
    p.add_argument("--train", help="training dataset (.nc; default: the built-in one)")
    p.add_argument("--out", required=True, help="parameter file to write (.npz)")
    p.set_defaults(run=_likelihood_fit)


def _add_monte_carlo_arguments(parser, *, runs: int, per: str, out: str) -> None:
    """How many runs, their seed, where the output goes, and whether to show progress."""
    parser.add_argument("--runs", type=int, default=runs, help=f"runs per {per} ({runs})")
    parser.add_argument("--decisions", type=int, default=72, help="decisions per run (72)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the runs (0)")
    parser.add_argument("--out", default=out, help=f"output directory ({out})")
    parser.add_argument("--quiet", action="store_true", help="no progress bars")


def _add_likelihood_argument(parser, default, suffix: str) -> None:
    parser.add_argument(
        "--likelihood",
        default=default,
        metavar="NAME",
        help=f"likelihood: {', '.join(LIKELIHOODS)}, an installed plug-in, or module:Name of "
        "one's own" + suffix,
    )


def _add_model_arguments(parser, defaults: bool) -> None:
    """The likelihood and the adaptive strategies' learners; without defaults they fall back
    on a recorded session's."""
    pick = (lambda value: value) if defaults else (lambda value: None)
    recorded = "" if defaults else " (default: as recorded)"
    _add_likelihood_argument(parser, pick("histogram"), recorded or " (histogram)")
    parser.add_argument(
        "--forward",
        default=pick("paper"),
        choices=sorted(FORWARD_MODELS),
        help="how the adaptive strategies learn Delta: paper (PIG, Eq. 14-18) "
        "or bayes (Dirichlet-categorical)" + (recorded or " (paper)"),
    )
    parser.add_argument(
        "--confidence",
        default=pick("paper"),
        choices=sorted(CONFIDENCES),
        help="their confidence alpha: paper (Eq. 19-22) or dbn (a dynamic "
        "Bayesian network)" + (recorded or " (paper)"),
    )
    parser.add_argument(
        "--prior",
        metavar="FILE",
        default=None,
        help="the class prior every decision starts from: a .npz of angle_probs [72] and/or "
        "position_probs [18] or [72, 18] (palpate.models.params.save_prior)"
        + (recorded or "; default: flat, as in the paper"),
    )


def _add_perception_arguments(parser, defaults: bool) -> None:
    """Online perception's arguments; without defaults they fall back on a recorded
    session's."""
    pick = (lambda value: value) if defaults else (lambda value: None)
    recorded = "" if defaults else " (default: as recorded)"
    _add_model_arguments(parser, defaults)
    parser.add_argument(
        "--params",
        metavar="FILE",
        default=None,
        help="fitted parameters (palpate likelihood fit); default: fit to the "
        "built-in training set" + recorded,
    )
    parser.add_argument(
        "--strategy",
        default=pick("weighted_prior"),
        choices=list(STRATEGIES),
        help="strategy" + (recorded or " (weighted_prior)"),
    )
    parser.add_argument(
        "--threshold",
        type=float,
        default=pick(0.5),
        metavar="BETA",
        help="belief threshold" + (recorded or " (0.5)"),
    )


def _add_bayes_argument(parser) -> None:
    from palpate.analysis.report import BAYES_RUNS

    parser.add_argument(
        "--bayes-runs",
        type=int,
        default=BAYES_RUNS,
        metavar="N",
        help=f"runs the Bayesian comparison reads ({BAYES_RUNS}; 0: none)",
    )


def _configure_jax() -> None:
    """A command's programs are served from JAX's persistent cache where an earlier command
    compiled them (the experiment's, a few seconds each; every one, not only those over JAX's
    default second: a NUTS fit's many small ones cost it 4-6 s a run), and the CPU is a device
    a core, so the Bayesian comparison's chains run in parallel
    (`palpate.analysis.bayes.chain_method`); the rest of palpate runs on the first and shares
    cores by threads, as before."""
    import jax

    from palpate.cores import a_cpu_device_a_core
    from palpate.io.datasets import compilation_cache_dir

    jax.config.update("jax_compilation_cache_dir", compilation_cache_dir())
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
    a_cpu_device_a_core()


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        if not 0 <= getattr(args, "seed", 0) < 2**32:  # every command's --seed, before any work
            raise ValueError(f"--seed must be in [0, 2**32), got {args.seed}")
        _configure_jax()
        args.run(args)
    except (ValueError, OSError, RuntimeError, ImportError) as error:
        print(f"palpate: error: {error}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("palpate: interrupted", file=sys.stderr)
        return 130
    return 0


if __name__ == "__main__":
    sys.exit(main())
