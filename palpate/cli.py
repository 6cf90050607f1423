"""The ``palpate`` command."""

from __future__ import annotations

import argparse
import contextlib
import signal
import sys
import time
from pathlib import Path

from palpate.adaptation import CONFIDENCES, FORWARD_MODELS, STRATEGIES
from palpate.exploration import OBJECTS, PAPER_THRESHOLDS
from palpate.models import LIKELIHOODS

__all__ = ["main"]


def _dataset_simulate(args) -> None:
    from palpate.io import datasets

    out = Path(args.out)
    for split in datasets.SPLITS:
        start = time.perf_counter()
        ds = datasets.simulate(split, args.seed)
        path = datasets.save(ds, out / f"{split}.nc")
        print(f"wrote {path} ({time.perf_counter() - start:.1f} s)")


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

    table = compare_likelihoods(datasets.load(args.train), datasets.load(args.test),
                                args.likelihoods, progress=not args.quiet)  # fmt: skip
    print(table.to_string(float_format=lambda x: f"{x:.3f}"))
    for path in write_comparison(table, args.out):
        print(f"wrote {path}")


def _reproduce(args) -> None:
    import jax

    from palpate.adaptation import strategy_named
    from palpate.analysis.likelihoods import compare_likelihoods, write_comparison
    from palpate.analysis.report import write_report
    from palpate.exploration import (
        DatasetEnvironment,
        SimulatedEnvironment,
        object_named,
        run_experiment,
    )
    from palpate.exploration.experiment import check_thresholds
    from palpate.io import datasets
    from palpate.models import likelihood_named

    # every argument is checked before any work
    likelihood, contour = likelihood_named(args.likelihood), object_named(args.object)
    names = [name for arg in args.strategies for name in arg.split(",") if name]
    strategies = [strategy_named(name, args.forward, args.confidence) for name in names]
    compared = [likelihood_named(name) for name in dict.fromkeys(args.compare_likelihoods)]
    thresholds = check_thresholds(args.thresholds)
    bayes = _bayes_runs(args)
    out = Path(args.out)
    timings, start = {}, time.perf_counter()
    train = datasets.default("train")
    test = datasets.default("test")
    simulated = args.environment == "simulated"
    # fresh taps come from the test collection's session: another mounting than training's
    environment = (SimulatedEnvironment(session=datasets.session("test")) if simulated
                   else DatasetEnvironment(test))  # fmt: skip
    params = likelihood.fit(train)
    timings["datasets_and_fit"] = round(time.perf_counter() - start, 1)
    results = run_experiment(
        likelihood, params, environment, strategies=strategies, thresholds=thresholds,
        n_runs=args.runs, n_decisions=args.decisions, key=jax.random.PRNGKey(args.seed),
        contour=contour, progress=not args.quiet,
    )  # fmt: skip
    timings["experiment"] = round(time.perf_counter() - start - sum(timings.values()), 1)
    results.attrs.update(seed=args.seed, object=args.object, forward=args.forward,
                         confidence=args.confidence)  # fmt: skip
    out.mkdir(parents=True, exist_ok=True)
    compressed = {name: {"zlib": True, "complevel": 4} for name in results.data_vars}
    results.to_netcdf(out / "results.nc", engine="h5netcdf", encoding=compressed)
    table = None
    if compared:
        table = compare_likelihoods(train, test, compared, progress=not args.quiet)
        write_comparison(table, out)
        timings["likelihoods"] = round(time.perf_counter() - start - sum(timings.values()), 1)
    index = write_report(results, out, contour=contour, likelihoods=table, timings=timings,
                         command="palpate " + " ".join(sys.argv[1:]),
                         progress=not args.quiet, **bayes)  # fmt: skip
    _print_summary(results)
    print(f"wrote {index} and results.nc ({time.perf_counter() - start:.0f} s)")


def _calibrate(args) -> None:
    from palpate.analysis.calibration import calibrate, session_ablation
    from palpate.analysis.figures import plot_calibration
    from palpate.analysis.paper import ANCHORS
    from palpate.analysis.report import markdown_table

    found = calibrate(n_design=args.design, n_polish=args.polish, runs=args.runs,
                      decisions=args.decisions, seed=args.seed,
                      progress=not args.quiet)  # fmt: skip
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    found.parameters.to_csv(out / "parameters.csv", index=False)
    found.anchors.to_csv(out / "anchors.csv", index=False)
    found.history.to_csv(out / "history.csv", index=False)
    ablation = session_ablation(found.values, runs=args.runs, decisions=args.decisions,
                                seed=args.seed, measured=found.curves)  # fmt: skip
    ablation.to_csv(out / "sessions.csv", index=False)
    fig = plot_calibration(found.curves, ANCHORS)
    fig.savefig(out / "calibration.png", dpi=110)
    (out / "index.md").write_text(
        f"# Calibration\n\n`palpate {' '.join(sys.argv[1:])}`: {len(found.history)} worlds, "
        f"{args.runs} runs of {args.decisions} decisions each, common random numbers (seed "
        f"{args.seed}).\n\n"
        f"## Free parameters\n\n{markdown_table(found.parameters, index=False)}\n\n"
        f"## The paper's Figure 5 anchors\n\n{markdown_table(found.anchors, index=False)}\n\n"
        "![calibration](calibration.png)\n\n## What the differences between sessions cost\n\n"
        "Active perception at the calibrated values, with each session spread set to zero in "
        "turn, and with train and test from one session:\n\n"
        f"{markdown_table(ablation.round(3), index=False)}\n"
    )  # fmt: skip
    print(found.parameters.drop(columns="reason").to_string(index=False))
    print(found.anchors.to_string(index=False))
    print(f"wrote {out / 'index.md'}")


def _print_summary(results) -> None:
    import numpy as np

    columns = ["angle_error_deg", "position_error_mm", "taps", "alpha"]
    summary = results[columns].mean(("run", "decision"))
    picked = sorted({results.threshold.values[np.argmin(np.abs(results.threshold.values - t))]
                     for t in (0.0, 0.5, 0.99)})  # fmt: skip
    print(summary.sel(threshold=picked).to_dataframe().round(3).to_string())


def _report(args) -> None:
    import pandas as pd
    import xarray as xr

    from palpate.analysis.report import write_report
    from palpate.exploration import object_named

    path = Path(args.results)
    if not path.exists():
        raise FileNotFoundError(f"no results file {path}")
    results = xr.load_dataset(path, engine="h5netcdf")
    if "strategy" not in results.dims or "angle_error_deg" not in results:
        raise ValueError(f"{path} does not hold experiment results (palpate reproduce writes them)")
    name = results.attrs.get("object")
    contour = object_named(name) if name else None
    table = path.with_name("likelihoods.csv")
    likelihoods = pd.read_csv(table, index_col=0) if table.exists() else None
    index = write_report(results, args.out, contour=contour, likelihoods=likelihoods,
                         command="palpate " + " ".join(sys.argv[1:]),
                         **_bayes_runs(args))  # fmt: skip
    print(f"wrote {index}")


def _bayes_argument(parser) -> None:
    parser.add_argument("--bayes-runs", type=int, metavar="N",
                        help="runs the Bayesian comparison reads (default: the report's, 100; "
                        "0: none)")  # fmt: skip


def _bayes_runs(args) -> dict:
    """``--bayes-runs`` as `write_report`'s keyword, if given; refused below 0."""
    if args.bayes_runs is None:
        return {}
    if args.bayes_runs < 0:
        raise ValueError(f"--bayes-runs must be >= 0, got {args.bayes_runs}")
    return {"bayes_runs": args.bayes_runs}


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
    if likelihood.name != name:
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
    from palpate.exploration import object_named
    from palpate.io.live import LivePerception

    likelihood, params = _fitted(config["likelihood"], config["params"])
    strategy = strategy_named(config["strategy"], config["forward"], config["confidence"])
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
    """SIGTERM raises KeyboardInterrupt meanwhile, so a kill stops the rig as Ctrl-C does."""

    def interrupt(signum, frame):
        raise KeyboardInterrupt(f"signal {signal.Signals(signum).name}")

    previous = signal.signal(signal.SIGTERM, interrupt)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


def _live(args) -> None:
    import jax

    from palpate.exploration import object_named
    from palpate.io.can import SkinId
    from palpate.io.live import Session, run_live
    from palpate.io.rig import real_rig, simulated_rig

    if not args.simulate and not (args.interface and args.channel and args.rcx):
        raise ValueError("the real rig needs --interface, --channel and --rcx; or use --simulate")
    skin = SkinId(args.board, args.triangle)
    config = {name: getattr(args, name) for name in ("likelihood", "params", "strategy",
              "forward", "confidence", "threshold", "max_taps", "decisions", "simulate",
              "interface", "channel", "rcx", "faults", "seed", "object", "start")}  # fmt: skip
    config.update(skin=list(skin), command="palpate " + " ".join(sys.argv[1:]))
    perception = _perception(config)
    directory = Path(args.session or f"sessions/{time.strftime('%Y%m%d-%H%M%S')}")
    session = Session(directory, config)
    print(f"recording the session in {directory}", flush=True)
    try:
        with contextlib.ExitStack() as stack:
            stack.enter_context(_sigterm_interrupts())
            if args.simulate:
                contour = object_named(args.object)
                start = args.start or [float(v) for v in contour.boundary(0.0)]
                rig = stack.enter_context(simulated_rig(
                    jax.random.PRNGKey(args.seed), start_mm=start, stimulus=contour,
                    fault_rate=args.faults, seed=args.seed, skin=skin,
                    listeners=[session.frames],
                ))  # fmt: skip
            else:
                rig = stack.enter_context(real_rig(
                    args.rcx, args.interface, args.channel, skin=skin, nxt_port=args.nxt_port,
                    speed=args.speed, listeners=[session.frames],
                ))  # fmt: skip
                if args.start:
                    rig.axes.move_to(*args.start)  # a positioning move, not bound by max_move_mm

            def show(decision):
                truth = None
                if args.simulate:
                    pose = rig.axes.stimulus.edge_pose(decision.x_mm, decision.y_mm)
                    truth = float(pose.angle_deg)
                _print_decision(decision, truth)

            try:
                run_live(rig, perception, n_decisions=args.decisions, session=session,
                         on_decision=show)  # fmt: skip
            except BaseException:
                rig.emergency_stop()  # whatever failed: inference, the disk, an interrupt
                raise
            dropped = {k: v for k, v in rig.sensor.dropped.items() if v}
    except BaseException as error:
        session.close(error)
        raise
    session.close()
    print(f"frames dropped: {dropped or 'none'}; wrote {directory}")


def _replay(args) -> None:
    from palpate.io.live import read_session, replay

    recording = read_session(args.session)
    config = dict(recording.config)
    chosen = ("likelihood", "params", "strategy", "forward", "confidence", "threshold")
    if args.likelihood not in (None, config["likelihood"]) and args.params is None:
        config["params"] = None  # the recorded parameters are another likelihood's
    config.update({name: getattr(args, name) for name in chosen if getattr(args, name) is not None})
    print(f"{len(recording.taps)} taps, {len(recording.decisions)} decisions recorded; the "
          f"session {recording.status or 'was cut short (no end recorded)'}")  # fmt: skip
    decisions, left = replay(recording, _perception(config), on_decision=_print_decision)
    same = sum(d.angle_deg == r["angle_deg"] and d.taps == r["taps"]
               for d, r in zip(decisions, recording.decisions, strict=False))  # fmt: skip
    print(f"{len(decisions)} decisions replayed, {same} as recorded; {left} taps left over")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="palpate", description="Active and adaptive Bayesian tactile perception."
    )
    commands = parser.add_subparsers(dest="command", required=True)

    reproduce = commands.add_parser(
        "reproduce", help="the paper's contour-following experiment on the simulated dataset"
    )
    reproduce.add_argument("--runs", type=int, default=100, help="runs per threshold (100)")
    reproduce.add_argument("--decisions", type=int, default=72, help="decisions per run (72)")
    reproduce.add_argument(
        "--thresholds",
        type=float,
        nargs="+",
        default=list(PAPER_THRESHOLDS),
        metavar="BETA",
        help="belief thresholds (0, 0.05, ..., 0.95, 0.99)",
    )
    reproduce.add_argument(
        "--likelihood",
        default="histogram",
        choices=sorted(LIKELIHOODS),
        help="likelihood (histogram, the paper's)",
    )
    reproduce.add_argument(
        "--strategies",
        nargs="+",
        default=list(STRATEGIES),
        metavar="NAME",
        help=f"strategies, separated by commas or spaces (all: {','.join(STRATEGIES)})",
    )
    reproduce.add_argument(
        "--forward",
        default="paper",
        choices=sorted(FORWARD_MODELS),
        help="how the adaptive strategies learn Delta: paper (PIG, Eq. 14-18; the default) or "
        "bayes (Dirichlet-categorical)",
    )
    reproduce.add_argument(
        "--confidence",
        default="paper",
        choices=sorted(CONFIDENCES),
        help="their confidence alpha: paper (Eq. 19-22; the default) or dbn (a dynamic "
        "Bayesian network)",
    )
    reproduce.add_argument("--object", default="circle", choices=sorted(OBJECTS))
    reproduce.add_argument(
        "--environment",
        default="dataset",
        choices=["dataset", "simulated"],
        help="recorded test taps (the paper's offline mode) or fresh ones",
    )
    reproduce.add_argument(
        "--compare-likelihoods",
        nargs="*",
        default=["histogram", "gaussian", "gaussian-full"],
        metavar="NAME",
        help="likelihoods compared in the report (histogram gaussian gaussian-full; none: skip)",
    )
    reproduce.add_argument("--out", default="reports/latest", help="report directory")
    reproduce.add_argument("--seed", type=int, default=0, help="seed of the runs (0)")
    reproduce.add_argument("--quiet", action="store_true", help="no progress bars")
    _bayes_argument(reproduce)
    reproduce.set_defaults(run=_reproduce)

    calibrate = commands.add_parser(
        "calibrate", help="fit the simulated world's free parameters to the paper's Figure 5"
    )
    calibrate.add_argument("--design", type=int, default=16, help="Sobol design points (16)")
    calibrate.add_argument("--polish", type=int, default=32,
                           help="Nelder-Mead evaluations from the design's best (32)")  # fmt: skip
    calibrate.add_argument("--runs", type=int, default=30, help="runs per evaluation (30)")
    calibrate.add_argument("--decisions", type=int, default=72, help="decisions per run (72)")
    calibrate.add_argument("--seed", type=int, default=0, help="seed of every evaluation (0)")
    calibrate.add_argument("--out", default="reports/calibration", help="output directory")
    calibrate.add_argument("--quiet", action="store_true", help="no progress bar")
    calibrate.set_defaults(run=_calibrate)

    report = commands.add_parser("report", help="rebuild a report from saved results")
    report.add_argument("results", help="a results.nc written by palpate reproduce")
    report.add_argument("--out", required=True, help="report directory")
    _bayes_argument(report)
    report.set_defaults(run=_report)

    live = commands.add_parser(
        "live", help="online perception and contour following on the rig (or --simulate)"
    )
    source = live.add_argument_group("rig")
    source.add_argument("--simulate", action="store_true",
                        help="a simulated fingertip on a virtual bus, simulated axes")  # fmt: skip
    source.add_argument("--interface", help="the fingertip's python-can interface (socketcan...)")
    source.add_argument("--channel", help="its channel (can0, ...)")
    source.add_argument("--rcx", metavar="URL", help="serial port of the RCX controller")
    source.add_argument("--speed", type=int, default=20, help="RCX speed, %% of its top (20)")
    source.add_argument("--nxt-port", default="A", choices=["A", "B", "C"],
                        help="NXT motor port of the tapper (A)")  # fmt: skip
    source.add_argument("--board", type=int, default=14, help="skin board id (14)")
    source.add_argument("--triangle", type=int, default=0, help="skin triangle id (0)")
    source.add_argument("--faults", type=float, default=0.0, metavar="RATE",
                        help="--simulate: fraction of frames spoilt on purpose (0)")  # fmt: skip
    _add_perception_arguments(live, defaults=True)
    live.add_argument("--decisions", type=int, default=36, help="decisions to take (36)")
    live.add_argument("--max-taps", type=int, default=50, help="cap on taps per decision (50)")
    live.add_argument("--session", metavar="DIR", help="where to record (sessions/<time>)")
    live.add_argument("--seed", type=int, default=0, help="--simulate: seed of the taps (0)")
    live.add_argument("--object", default="circle", choices=sorted(OBJECTS),
                      help="the object on the table: simulated, and its perimeter sets the step "
                      "along the contour (circle)")  # fmt: skip
    live.add_argument("--start", type=float, nargs=2, metavar=("X_MM", "Y_MM"),
                      help="where to start (default: where the rig stands; simulated: the "
                      "object's edge at polar angle 0)")  # fmt: skip
    live.set_defaults(run=_live)

    replay = commands.add_parser("replay", help="rerun online inference on a recorded session")
    replay.add_argument("session", help="a session directory written by palpate live")
    _add_perception_arguments(replay, defaults=False)
    replay.set_defaults(run=_replay)

    dataset = commands.add_parser("dataset", help="simulate, inspect and plot tap datasets")
    actions = dataset.add_subparsers(dest="action", required=True)

    simulate = actions.add_parser("simulate", help="collect train.nc and test.nc, simulated")
    simulate.add_argument("--out", required=True, help="directory to write train.nc and test.nc")
    simulate.add_argument("--seed", type=int, default=0, help="seed of the noise (default 0)")
    simulate.set_defaults(run=_dataset_simulate)

    info = actions.add_parser("info", help="summarise a dataset file")
    info.add_argument("path")
    info.set_defaults(run=_dataset_info)

    plot = actions.add_parser("plot", help="taxel pressures along the band (paper's Figure 3)")
    plot.add_argument("path")
    plot.add_argument("--out", required=True, help="PNG file to write")
    plot.add_argument("--orientations", type=float, nargs="+", default=[0.0, 80.0, 160.0],
                      metavar="DEG", help="orientations to draw (default 0 80 160)")  # fmt: skip
    plot.set_defaults(run=_dataset_plot)

    likelihood = commands.add_parser("likelihood", help="fit and compare likelihoods")
    actions = likelihood.add_subparsers(dest="action", required=True)
    compare = actions.add_parser("compare", help="held-out log-likelihood and one-tap errors")
    compare.add_argument("--train", required=True, help="training dataset (.nc)")
    compare.add_argument("--test", required=True, help="test dataset (.nc)")
    compare.add_argument(
        "--likelihoods",
        nargs="+",
        default=list(LIKELIHOODS),
        metavar="NAME",
        help=f"likelihoods to compare (default: {' '.join(LIKELIHOODS)})",
    )
    compare.add_argument("--out", default=".", help="directory for likelihoods.csv and .json")
    compare.add_argument("--quiet", action="store_true", help="no progress bar")
    compare.set_defaults(run=_likelihood_compare)
    fit = actions.add_parser("fit", help="fit a likelihood and save its parameters (.npz)")
    fit.add_argument("--likelihood", default="histogram", choices=sorted(LIKELIHOODS))
    fit.add_argument("--train", help="training dataset (.nc; default: the built-in one)")
    fit.add_argument("--out", required=True, help="parameter file to write (.npz)")
    fit.set_defaults(run=_likelihood_fit)
    return parser


def _add_perception_arguments(parser, defaults: bool) -> None:
    """Perception's arguments; without defaults they fall back on a recorded session's."""
    pick = (lambda value: value) if defaults else (lambda value: None)
    recorded = "" if defaults else " (default: as recorded)"
    parser.add_argument("--likelihood", default=pick("histogram"), choices=sorted(LIKELIHOODS),
                        help="likelihood" + (recorded or " (histogram)"))  # fmt: skip
    parser.add_argument("--params", metavar="FILE", default=None,
                        help="fitted parameters (palpate likelihood fit); default: fit to the "
                        "built-in training set" + recorded)  # fmt: skip
    parser.add_argument("--strategy", default=pick("weighted_prior"), choices=list(STRATEGIES),
                        help="strategy" + (recorded or " (weighted_prior)"))  # fmt: skip
    parser.add_argument("--forward", default=pick("paper"), choices=sorted(FORWARD_MODELS),
                        help="their forward model" + (recorded or " (paper)"))  # fmt: skip
    parser.add_argument("--confidence", default=pick("paper"), choices=sorted(CONFIDENCES),
                        help="their confidence" + (recorded or " (paper)"))  # fmt: skip
    parser.add_argument("--threshold", type=float, default=pick(0.5), metavar="BETA",
                        help="belief threshold" + (recorded or " (0.5)"))  # fmt: skip


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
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
