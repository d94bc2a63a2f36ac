"""Subcommands from demonstration to imitation: record, learn, imitate, experiment, demo."""

from __future__ import annotations

import argparse
import json
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from telerehab.config.master import MasterConfig
    from telerehab.config.slave import SlaveConfig
    from telerehab.experiments.modality import ModalityConfig
    from telerehab.viz import Sink


def _configs(args: argparse.Namespace) -> tuple[MasterConfig, SlaveConfig]:
    from telerehab.config.master import MasterConfig, load_master_config
    from telerehab.config.slave import SlaveConfig, load_slave_config

    mcfg = load_master_config(args.master_config) if args.master_config else MasterConfig()
    scfg = load_slave_config(args.slave_config) if args.slave_config else SlaveConfig()
    return mcfg, scfg


@contextmanager
def _progress_bar(total: int, desc: str, enabled: bool) -> Iterator[Any]:
    from tqdm import tqdm

    bar = tqdm(total=total, desc=desc, unit="step", disable=not enabled, dynamic_ncols=True)
    try:
        yield bar
    finally:
        bar.close()


def _stepper(bar: Any) -> Callable[[str], None]:
    """A progress callback that advances ``bar`` by one step and shows ``msg``."""

    def step(msg: str) -> None:
        bar.set_postfix_str(msg)
        bar.update(1)

    return step


@contextmanager
def _sink(spec: str, recording_id: str) -> Iterator[Sink | None]:
    if spec == "off":
        yield None
        return
    from telerehab.viz import open_sink

    sink = open_sink(spec, app_id="telerehab", recording_id=recording_id, role="experiment")
    try:
        yield sink
    finally:
        sink.close()


def _cmd_record(args: argparse.Namespace) -> int:
    from telerehab.data import Dataset
    from telerehab.experiments.demonstrations import SessionPlan, record_session, recorded_keys

    mcfg, scfg = _configs(args)
    if args.seed is not None:
        import dataclasses

        mcfg = dataclasses.replace(mcfg, seed=args.seed)
        scfg = dataclasses.replace(scfg, seed=args.seed)
    modalities = tuple(m.strip() for m in args.modality.split(",") if m.strip())
    plan = SessionPlan(
        participants=tuple(range(1, args.participants + 1)),
        trials=args.trials,
        modalities=modalities,  # validated by SessionPlan
        trial_duration_s=args.duration_s,
    )
    out = Path(args.out)
    if (out / "dataset.json").exists():
        dataset = Dataset.open(out)
        skip = recorded_keys(dataset.episodes())
    else:
        dataset = Dataset.create(out)
        skip = set()
    todo = [k for k in plan.trial_keys() if k not in skip]
    with _progress_bar(len(todo), "recording", not args.quiet) as bar:
        infos = record_session(
            dataset,
            mcfg,
            scfg,
            plan,
            realtime=args.clock == "realtime",
            progress=_stepper(bar),
            skip=skip,
            processes=args.clock == "realtime",
            master_config=args.master_config,
            slave_config=args.slave_config,
            jobs=_jobs(args, args.clock == "realtime"),
        )
    print(f"recorded {len(infos)} episodes into {out} ({len(skip)} were already there)")
    return 0


def _cmd_learn(args: argparse.Namespace) -> int:
    from telerehab.data import Dataset
    from telerehab.experiments.modality import demonstrations_of
    from telerehab.learning.skill import LearnConfig, learn_skill, save_skill

    cfg = LearnConfig(
        n_components_state=args.components,
        n_components_time=args.time_components,
        selection=args.select,
        seed=args.seed,
    )
    demos = []
    sources = []
    for path in args.datasets:
        dataset = Dataset.open(path)
        infos = [
            i
            for i in dataset.episodes()
            if i.status in ("complete", "recovered")
            and (args.participant is None or i.meta.participant == args.participant)
            and (args.modality is None or i.meta.modality == args.modality)
        ]
        demos += demonstrations_of(dataset, infos, cfg)
        sources += [f"{path}:{i.episode_id}" for i in infos]
    if not demos:
        from telerehab.errors import DatasetError

        raise DatasetError(
            f"no usable episodes in {', '.join(args.datasets)} for participant "
            f"{args.participant if args.participant is not None else 'any'}, modality "
            f"{args.modality or 'any'}"
        )
    skill = learn_skill(demos, cfg, metadata={"episodes": sources})
    path = save_skill(args.out, skill)
    p = skill.policy
    print(
        f"learned from {len(demos)} demonstrations: K = {skill.state_model.n_components} "
        f"(state), {skill.time_model.n_components} (time); goal {1e3 * p.goal_m:.1f} mm"
    )
    print(f"model: {path}")
    return 0


def _cmd_imitate(args: argparse.Namespace) -> int:
    from telerehab.config.slave import SlaveConfig, load_slave_config
    from telerehab.experiments.imitation import run_imitation
    from telerehab.learning.skill import load_skill
    from telerehab.process import stop_on_signals

    skill = load_skill(args.model)
    scfg = load_slave_config(args.slave_config) if args.slave_config else SlaveConfig()
    with stop_on_signals() as stop:
        result = run_imitation(scfg, skill, args.duration_s, clock_mode=args.clock, stop=stop)
    s = result.summary()
    print(
        f"imitation ({args.clock}): goal {1e3 * result.goal_m:.1f} mm, final "
        f"{1e3 * result.final_position_m:.1f} mm, overshoot {1e3 * result.overshoot_m:.2f} mm, "
        f"rest speed {1e3 * result.rest_speed_m_s:.3f} mm/s, end stop "
        f"{result.end_stop_force_n:.2f} N, mean GMR variance "
        f"{1e6 * result.var_mean_m2_s2:.1f} (mm/s)²: "
        f"{'reached' if result.reached else 'NOT reached'}"
    )
    if args.out:
        out = Path(args.out)
        out.mkdir(parents=True, exist_ok=True)
        result.table.save_npz(out / "imitation.npz", {"model": str(args.model), **s})
        (out / "imitation.json").write_text(json.dumps(s, indent=2, sort_keys=True) + "\n")
        print(f"signals: {out / 'imitation.npz'}")
    return 0 if result.reached else 3


def run_modality(args: argparse.Namespace, participants: int, trials: int, out: Path) -> int:
    """Run the modality experiment with a progress bar; print where the results are."""
    from telerehab.experiments.modality import ModalityConfig, run_modality_experiment
    from telerehab.learning.skill import LearnConfig

    mcfg, scfg = _configs(args)
    cfg = ModalityConfig(
        participants=participants, trials=trials, seed=args.seed, learn=LearnConfig(seed=args.seed)
    )
    if getattr(args, "seeds", None) is not None:
        return run_modality_seeds_cli(args, cfg, out)
    steps = participants * 2 * (trials + 2)
    rrd = out / "recording.rrd"
    rerun = args.rerun or "save"
    spec = rerun if rerun != "save" else f"save={rrd}"
    t0 = time.perf_counter()
    with (
        _sink(spec, f"modality-{args.seed}") as sink,
        _progress_bar(steps, "modality", not args.quiet) as bar,
    ):
        report = run_modality_experiment(
            out,
            cfg,
            mcfg,
            scfg,
            sink=sink,
            progress=_stepper(bar),
            jobs=_jobs(args, False),
        )
    elapsed = time.perf_counter() - t0
    tt = report["t_test"]
    reached = sum(r["reached"] for r in report["imitation"])
    print(
        f"{participants} participants × {trials} trials × 2 modalities in {elapsed:.0f} s; "
        f"imitation reached the goal in {reached}/{len(report['imitation'])} runs"
    )
    if tt["p_value"] is not None:
        print(f"t-test on the mean GMR variance, RMKT vs TMKT: p = {tt['p_value']:.4f}")
    print(
        f"TMKT/RMKT ratio of the mean variances: {report['effect']['ratio']:.2f} "
        f"(paper {report['effect']['paper_ratio']:.2f}; one seed: --seeds 0-9 for the spread)"
    )
    print(f"report: {out / 'report.md'}  ({out / 'report.json'})")
    if spec.startswith("save="):
        print(f"recording: {rrd}  (open with: telerehab view {rrd})")
    return 0 if report["all_reached"] else 3


def run_modality_seeds_cli(args: argparse.Namespace, cfg: ModalityConfig, out: Path) -> int:
    """``experiment modality --seeds``: one run per seed, then the statistics over seeds."""
    from telerehab.experiments.modality import parse_seeds, run_modality_seeds, seed_folder

    mcfg, scfg = _configs(args)
    seeds = parse_seeds(args.seeds)
    rerun = args.rerun or "off"

    @contextmanager
    def sink_for(seed: int) -> Iterator[Sink | None]:
        rrd = out / seed_folder(seed) / "recording.rrd"
        with _sink(rerun if rerun != "save" else f"save={rrd}", f"modality-{seed}") as sink:
            yield sink

    steps = len(seeds) * cfg.participants * 2 * (cfg.trials + 2)
    t0 = time.perf_counter()
    with _progress_bar(steps, "modality", not args.quiet) as bar:
        report = run_modality_seeds(
            out, cfg, seeds, mcfg, scfg,
            progress=_stepper(bar), sink_for=sink_for, jobs=_jobs(args, False),
        )
    eff = report["effect"]
    ci = eff["ratio_ci95"]
    share = eff["share_p_below_0_05"]
    print(f"{len(seeds)} seeds in {time.perf_counter() - t0:.0f} s")
    print(
        f"TMKT/RMKT ratio of the mean variances: {eff['ratio_mean']:.2f} over seeds"
        + (f", 95 % interval [{ci[0]:.2f}, {ci[1]:.2f}]" if ci else "")
        + f" (paper {eff['paper_ratio']:.2f})"
    )
    if share is not None:
        print(f"p < 0.05 in {100 * share:.0f} % of the seeds")
    print(f"report: {out / 'report.md'}  ({out / 'report.json'})")
    return 0 if report["all_reached"] else 3


def _floats(text: str, what: str) -> tuple[float, ...]:
    from telerehab.errors import ConfigError

    try:
        return tuple(float(x) for x in text.split(",") if x.strip())
    except ValueError:
        raise ConfigError(f"{what} = {text!r}: expected comma-separated numbers") from None


def run_sweep(args: argparse.Namespace) -> int:
    """Run the delay sweep with a progress bar; print the verdicts and where the results are."""
    from telerehab.experiments.delay_sweep import run_delay_sweep
    from telerehab.experiments.sweep_config import SweepConfig

    mcfg, scfg = _configs(args)
    modes = tuple(m.strip() for m in args.passivity.split(",") if m.strip())
    cfg = SweepConfig(
        delays_ms=_floats(args.delays_ms, "--delays-ms"),
        jitter_pct=args.jitter_pct,
        loss_pct=args.loss_pct,
        passivity=modes,  # validated by SweepConfig
        trials=args.trials,
        seed=args.seed,
        clock=args.clock,
    )
    out = Path(args.out)
    rrd = out / "recording.rrd"
    spec = args.rerun if args.rerun != "save" else f"save={rrd}"
    steps = len(cfg.delays_ms) * len(cfg.passivity)
    jobs = _jobs(args, cfg.clock == "realtime")
    t0 = time.perf_counter()
    with (
        _sink(spec, f"delay-sweep-{args.seed}") as sink,
        _progress_bar(steps, "delay sweep", not args.quiet) as bar,
    ):
        report = run_delay_sweep(
            out, cfg, mcfg, scfg, sink=sink, progress=_stepper(bar), jobs=jobs
        )
    print(
        f"{len(report['rows'])} points in {time.perf_counter() - t0:.0f} s "
        f"({jobs} at a time)"
    )
    for mode, delay in report["smallest_unstable_delay_ms"].items():
        verdict = "stable at every delay" if delay is None else f"first not stable at {delay:g} ms"
        print(f"passivity {mode}: {verdict}")
    print(f"report: {out / 'report.md'}  ({out / 'report.json'})")
    if spec.startswith("save="):
        print(f"recording: {rrd}")
    return 0


def run_faults_cli(args: argparse.Namespace) -> int:
    """Run the faults experiment with a progress bar; exit 3 if any fault failed."""
    from telerehab.experiments.faults import FaultsConfig, parse_faults, run_faults

    cfg = FaultsConfig(seed=args.seed, faults=parse_faults(args.only))
    out = Path(args.out)
    t0 = time.perf_counter()
    with _progress_bar(len(cfg.faults), "faults", not args.quiet) as bar:
        report = run_faults(out, cfg, progress=_stepper(bar))
    for row in report["rows"]:
        hold_ms = row.get("time_to_hold_ms")
        hold = "not needed" if row.get("hold_needed") is False else "–"
        if hold_ms is not None:
            hold = f"after {hold_ms:.0f} ms"
        failures = f" ({'; '.join(row['failures'])})" if row.get("failures") else ""
        print(
            f"{row['fault']}: {'PASS' if row['passed'] else 'FAIL'}; hold {hold}, peak force "
            f"{row.get('peak_force_n')} N, peak speed {row.get('peak_speed_m_s')} m/s, recovered "
            f"{row.get('recovered')}, episodes lost {row.get('episodes_lost')}{failures}"
        )
    print(f"{len(report['rows'])} faults in {time.perf_counter() - t0:.0f} s")
    print(f"report: {out / 'report.md'}  ({out / 'report.json'})")
    return 0 if report["all_passed"] else 3


def _cmd_experiment(args: argparse.Namespace) -> int:
    if args.experiment == "assist":
        return run_assist(args)
    if args.experiment == "delay-sweep":
        return run_sweep(args)
    if args.experiment == "faults":
        return run_faults_cli(args)
    return run_modality(args, args.participants, args.trials, Path(args.out))


def run_assist(args: argparse.Namespace) -> int:
    """Run the seed 002 assist experiment; print the ablation and where the results are."""
    from telerehab.config.slave import SlaveConfig, load_slave_config
    from telerehab.experiments.assist import POPULATIONS, AssistConfig, run_assist_experiment

    scfg = load_slave_config(args.slave_config) if args.slave_config else SlaveConfig()
    populations = POPULATIONS if args.therapist == "both" else (args.therapist,)
    cfg = AssistConfig(
        assisted=args.assisted,
        unassisted=args.unassisted,
        runs=args.runs,
        seed=args.seed,
        populations=populations,
    )
    out = Path(args.out)
    rrd = out / "recording.rrd"
    spec = args.rerun if args.rerun != "save" else f"save={rrd}"
    steps = len(populations) * (cfg.assisted + cfg.unassisted + 6 * cfg.runs)
    with (
        _sink(spec, f"assist-{args.seed}") as sink,
        _progress_bar(steps, "assist", not args.quiet) as bar,
    ):
        report = run_assist_experiment(out, cfg, scfg, sink=sink, progress=_stepper(bar))
    for pop, rows in report["ablation"].items():
        print(f"{pop}: net MAE / AE_max / rho | f_T vs therapist MAE / AE_max / rho | shortfall")
        for r in rows:
            v = r["vs_therapist"]
            print(
                f"  {r['method']:<12} {_fmt(r['mae_n'])} / {_fmt(r['ae_max_n'])} / "
                f"{_fmt(r['rho'])} | {_fmt(v['mae_n'])} / {_fmt(v['ae_max_n'])} / "
                f"{_fmt(v['rho'])} | {_fmt(r['goal_shortfall_mm'], 1)} mm, reached "
                f"{r['reached_runs']}/{len(r['runs'])}"
            )
    print("seed 002: MAE 1.8763 N, AE_max 8.012 N, rho 0.4034")
    print(f"report: {out / 'report.md'}  ({out / 'report.json'})")
    if spec.startswith("save="):
        print(f"recording: {rrd}")
    return 0


def _fmt(value: float | None, digits: int = 2) -> str:
    return "-" if value is None else f"{value:.{digits}f}"


def _cmd_demo(args: argparse.Namespace) -> int:
    out = Path(args.out) if args.out else Path("runs") / time.strftime("demo-%Y%m%d-%H%M%S")
    return run_modality(args, 2, 3, out)


def _add_common(p: argparse.ArgumentParser) -> None:
    p.add_argument("--master-config", help="master TOML (therapist population, master, link)")
    p.add_argument("--slave-config", help="slave TOML (robot, drawer, patient, link)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")


def _add_jobs(p: argparse.ArgumentParser, what: str) -> None:
    p.add_argument(
        "--jobs",
        type=int,
        default=None,
        help=f"{what} run at once in worker processes (lockstep only; default: the CPUs this "
        "process may use, 1 with the real-time clock). The results do not depend on it",
    )


def _jobs(args: argparse.Namespace, realtime: bool) -> int:
    """``--jobs``, or its default: every usable CPU in lockstep, one on the wall clock."""
    from telerehab.experiments.parallel import usable_cpus

    if args.jobs is not None:
        return int(args.jobs)
    return 1 if realtime else usable_cpus()


def add_learning_parsers(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """``record``, ``learn``, ``imitate``, ``experiment modality`` and ``demo``."""
    demo = sub.add_parser(
        "demo",
        help="a full session on the embedded simulated default: "
        "2 participants × 3 trials per modality, learn, imitate, report",
    )
    demo.add_argument("--out", help="run folder (default runs/demo-<time>)")
    demo.add_argument("--seed", type=int, default=0)
    demo.add_argument(
        "--rerun",
        default="save",
        help="save (recording.rrd in the run folder, default) | off | spawn | "
        "connect[=URL] | serve | save=PATH",
    )
    _add_jobs(demo, "trials, then learning and imitation per participant and modality,")
    _add_common(demo)
    demo.set_defaults(func=_cmd_demo)

    rec = sub.add_parser("record", help="record demonstrations into a dataset")
    rec.add_argument("--out", required=True, help="dataset folder (resumed if it exists)")
    rec.add_argument("--participants", type=int, default=4)
    rec.add_argument("--trials", type=int, default=5, help="trials per participant and modality")
    rec.add_argument("--modality", default="rmkt,tmkt", help="rmkt, tmkt or rmkt,tmkt")
    rec.add_argument("--duration-s", type=float, default=10.0, help="simulated seconds per trial")
    rec.add_argument(
        "--clock",
        choices=["lockstep", "realtime"],
        default="lockstep",
        help="lockstep (default, one process) or realtime (TMKT over two processes)",
    )
    rec.add_argument("--seed", type=int, default=None, help="overrides the configs' seed")
    _add_jobs(rec, "trials")
    _add_common(rec)
    rec.set_defaults(func=_cmd_record)

    learn = sub.add_parser("learn", help="learn a skill (GMM/GMR + stable policy) from datasets")
    learn.add_argument("datasets", nargs="+", help="dataset folders")
    learn.add_argument("--out", required=True, help="model file (NAME.npz; NAME.time.npz beside)")
    learn.add_argument("--participant", type=int, default=None, help="only this participant")
    learn.add_argument("--modality", choices=["rmkt", "tmkt"], default=None)
    learn.add_argument("--components", type=int, default=12, help="K of the state model")
    learn.add_argument("--time-components", type=int, default=16, help="K of the time model")
    learn.add_argument(
        "--select",
        choices=["fixed", "bic", "heldout"],
        default="fixed",
        help="choose K of the state model by BIC or held-out likelihood",
    )
    learn.add_argument("--seed", type=int, default=0)
    learn.set_defaults(func=_cmd_learn)

    imitate = sub.add_parser("imitate", help="the slave alone, driven by a learned skill")
    imitate.add_argument("--model", required=True, help="skill file from `telerehab learn`")
    imitate.add_argument("--slave-config", help="slave TOML")
    imitate.add_argument("--duration-s", type=float, default=12.0)
    imitate.add_argument("--clock", choices=["lockstep", "realtime"], default="lockstep")
    imitate.add_argument("--out", default=None, help="folder for the signals")
    imitate.set_defaults(func=_cmd_imitate)

    exp = sub.add_parser("experiment", help="experiments that write a report folder")
    exp_sub = exp.add_subparsers(dest="experiment", required=True)
    mod = exp_sub.add_parser("modality", help="RMKT vs TMKT (seed 003 Fig. 7c, t-test, Fig. 8)")
    mod.add_argument("--participants", type=int, default=4)
    mod.add_argument("--trials", type=int, default=5)
    which = mod.add_mutually_exclusive_group()
    which.add_argument("--seed", type=int, default=0, help="one seed (default 0)")
    which.add_argument(
        "--seeds",
        default=None,
        metavar="0-9|0,3,7",
        help="several seeds: one run folder each (seedSSS/), and the statistics over seeds "
        "(ratio with its 95 %% interval, Hedges' g and p per seed) in the run folder",
    )
    mod.add_argument("--out", required=True, help="run folder")
    mod.add_argument(
        "--rerun",
        default=None,
        help="as for `telerehab demo` (default save with one seed, off with --seeds; save "
        "with --seeds writes seedSSS/recording.rrd)",
    )
    _add_jobs(mod, "trials, then learning and imitation per participant and modality,")
    _add_common(mod)
    mod.set_defaults(func=_cmd_experiment)
    assist = exp_sub.add_parser(
        "assist", help="seed 002: per-Gaussian assistive stiffness, the robot assisting alone"
    )
    assist.add_argument("--seed", type=int, default=0)
    assist.add_argument("--out", required=True, help="run folder")
    assist.add_argument("--assisted", type=int, default=3, help="assisted demonstrations")
    assist.add_argument("--unassisted", type=int, default=3, help="unassisted demonstrations")
    assist.add_argument(
        "--runs", type=int, default=3, help="robot-assisted reproductions per method"
    )
    assist.add_argument(
        "--therapist",
        choices=("affine_spring", "velocity_reaction", "both"),
        default="both",
        help="which simulated therapist population demonstrates (default: both)",
    )
    assist.add_argument("--rerun", default="save", help="as for `telerehab demo`")
    _add_common(assist)
    assist.set_defaults(func=_cmd_experiment)
    sweep = exp_sub.add_parser(
        "delay-sweep", help="TMKT at growing delays, with and without time-domain passivity"
    )
    sweep.add_argument(
        "--delays-ms",
        default="0,5,10,20,50,100,200,400",
        help="one-way delays in each direction [ms], comma-separated",
    )
    sweep.add_argument("--jitter-pct", type=float, default=10.0, help="jitter, %% of the delay")
    sweep.add_argument("--loss-pct", type=float, default=2.0, help="Bernoulli loss [%%]")
    sweep.add_argument(
        "--passivity",
        default="off,off_damped,tdpa",
        help="settings, comma-separated, of off, off_damped (off with TDPA's master-port "
        "damper) and tdpa",
    )
    sweep.add_argument("--trials", type=int, default=3, help="demonstrations per point")
    sweep.add_argument("--seed", type=int, default=0)
    sweep.add_argument("--out", required=True, help="run folder")
    sweep.add_argument("--rerun", default="save", help="as for `telerehab demo`")
    sweep.add_argument(
        "--clock",
        choices=("lockstep", "realtime"),
        default="lockstep",
        help="lockstep: one process, simulated time (default); realtime: every trial as two "
        "processes over Zenoh on loopback at 1 kHz",
    )
    _add_jobs(sweep, "points")
    _add_common(sweep)
    sweep.set_defaults(func=_cmd_experiment)
    faults = exp_sub.add_parser(
        "faults",
        help="crashes, link faults, a router restart and a clock jump against a live TMKT "
        "session of two processes: the slave's safety cases",
    )
    faults.add_argument("--seed", type=int, default=0)
    faults.add_argument("--out", required=True, help="run folder")
    faults.add_argument(
        "--only",
        default=None,
        metavar="NAME,...",
        help="only these faults (master_crash, slave_crash, link_flapping, burst_loss, "
        "delay_steps, router_restart, clock_jump); default all",
    )
    faults.add_argument("--quiet", action="store_true", help="no progress bar")
    faults.set_defaults(func=_cmd_experiment)
