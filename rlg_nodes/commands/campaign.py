"""`rlg campaign`: Monte Carlo landings over uncertain conditions, with error bars (no ROS)."""

from __future__ import annotations

import argparse
import json
import os
import shutil
import sys
from pathlib import Path

from rlg_nodes.ros.stop_signals import StopRequest
from rlg_sim.params.config import ConfigError


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "campaign",
        help="probability of each landing outcome over uncertain conditions (Monte Carlo, "
        "local workers or a Dask cluster)",
        description="Draw seeded landings from the distributions in SPEC (YAML: one entry per "
        "parameter-file key: {uniform: [lo, hi]}, {normal: [mean, sd]} with optional "
        "clip: [lo, hi], {choice: [...]} with optional p: [...], or a plain value), land "
        "them in chunks through the same batched plant as `rlg sweep` (true roll), and "
        "report each outcome's probability with its 95 %% Wilson interval, the inputs that "
        "drive each failure, and the worst landings with the `rlg sim` command that replays "
        "each. The same seed gives the same landings however the work is split.",
    )
    p.add_argument("spec", nargs="?", type=Path, metavar="SPEC.yaml",
                   help="the distributions (optional with --resume: the directory's copy)")
    p.add_argument("--samples", type=int, metavar="N", default=None,
                   help="landings to draw (default 1000; with --resume, the campaign's)")
    p.add_argument("--seed", type=int, metavar="S", default=None, help="seed (default 0)")
    p.add_argument("--method", choices=("random", "lhs", "sobol"), default=None,
                   help="sampling: independent points (default), Latin hypercube, or "
                   "scrambled Sobol' (scipy.stats.qmc)")
    p.add_argument("--config", type=Path, default=None,
                   help="parameter file (default: config/prototype.yaml)")
    p.add_argument("--duration", type=float, metavar="S", default=None,
                   help="simulated time of each landing (default: the file's)")
    p.add_argument("--chunk-size", type=int, metavar="N", default=None,
                   help="landings per task (default 2048)")
    where = p.add_mutually_exclusive_group()
    where.add_argument("--workers", type=int, metavar="N", default=None,
                       help="local worker processes (default: every core)")
    where.add_argument("--scheduler", metavar="tcp://HOST:8786", default=None,
                       help="run the chunks on this Dask distributed scheduler's workers "
                       "(each needs rlg installed)")
    p.add_argument("--out", type=Path, metavar="DIR", default=None,
                   help="write the chunks as they finish, samples.csv, report.json, "
                   "failure_vs_inputs.png and distributions.png")
    p.add_argument("--resume", type=Path, metavar="DIR", default=None,
                   help="continue the campaign written in DIR (its chunks are kept)")
    p.add_argument("--until-ci", type=float, metavar="W", default=None,
                   help="stop once every outcome's interval is narrower than W (e.g. 0.01)")
    p.add_argument("--json", action="store_true",
                   help="print exactly one JSON object (the report) on stdout")
    p.set_defaults(func=run)


def _print_report(rep: dict) -> None:
    early = ", stopped early: the intervals are narrow enough" if rep["stopped_early"] else ""
    print(f"{rep['samples']} landings of {rep['duration_s']:g} s ({rep['method']}, seed "
          f"{rep['seed']}{early})"
          f"; {rep['landings_run']} run in {rep['wall_s']:.1f} s on {rep['ran_on']}"
          + (f" ({rep['landings_per_s']:g} landings/s)" if rep["landings_per_s"] else "")
          + (f", {rep['chunks_loaded']} chunks resumed" if rep["chunks_loaded"] else ""))
    print(f"{'outcome':18s} {'p':>7s}   95 % interval       count")
    for name, v in rep["probabilities"].items():
        print(f"{name:18s} {v['p']:7.4f}   [{v['ci_low']:.4f}, {v['ci_high']:.4f}]  "
              f"{v['count']:6d}")
    if rep["drivers"]:
        print("drivers (share of the failure's variance each input explains alone; + rises "
              "with it):")
        for name, ranked in rep["drivers"].items():
            top = ", ".join(f"{r['key']} {r['index']:.3f}"
                            + ({1: " (+)", -1: " (-)"}.get(r["direction"], ""))
                            for r in ranked[:4])
            print(f"  {name:17s} {top}")
    d = rep["distributions"]

    def q(x: dict, unit: str) -> str:
        if not x["n"]:
            return "none"
        return (f"median {x['median']:.3g} {unit}, 5-95 % {x['p05']:.3g}-{x['p95']:.3g}, "
                f"max {x['max']:.3g}")
    print(f"settle time   {q(d['level_settle_s'], 's')} (levelled landings)")
    print(f"max |roll|    {q(d['max_abs_roll_deg'], 'deg')}")
    print(f"peak torque   {q(d['peak_joint_torque_nm'], 'N m')}")
    worst = [w for w in rep["worst_cases"] if w["outcome"] != "levelled"][:5]
    if worst:
        print("worst landings (replay one alone with its command):")
        for w in worst:
            print(f"  #{w['sample']} {w['outcome']}, max |roll| {w['max_abs_roll_deg']:.1f} deg:"
                  f"\n    {w['replay']}")


def run(args: argparse.Namespace) -> int:
    from rlg_nodes.ros.node_params import load_model_params
    from rlg_sim.params.params import save_params
    from rlg_sim.studies.campaign import DEFAULT_CHUNK, prepare, run_campaign
    from rlg_sim.studies.campaign_spec import SpecError, load_spec
    from rlg_sim.studies.campaign_stats import report

    from .sweep import ProgressBar

    def fail(msg: str) -> int:
        print(f"rlg campaign: {msg}", file=sys.stderr)
        return 2

    out = args.resume if args.resume is not None else args.out
    if args.resume is not None and args.out is not None and args.out != args.resume:
        return fail("--resume DIR writes into DIR: leave out --out, or give the same DIR")
    manifest: dict = {}
    if args.resume is not None:
        mpath = args.resume / "manifest.json"
        if not mpath.is_file():
            return fail(f"--resume {args.resume}: no campaign there (no manifest.json)")
        manifest = json.loads(mpath.read_text())
    spec_path = args.spec if args.spec is not None else (
        args.resume / "spec.yaml" if args.resume is not None else None)
    if spec_path is None:
        return fail("give the campaign's SPEC.yaml (or --resume DIR)")
    config = args.config if args.config is not None else (
        args.resume / "params.yaml" if args.resume is not None else None)
    workers = args.workers if args.workers is not None else (os.cpu_count() or 1)
    if workers < 1:
        return fail(f"--workers {workers}: expected at least 1")
    try:
        spec = load_spec(spec_path)
        params = load_model_params(config)
        campaign = prepare(
            params, spec,
            args.samples if args.samples is not None else manifest.get("samples", 1000),
            seed=args.seed if args.seed is not None else manifest.get("seed", 0),
            method=args.method or manifest.get("method", "random"),
            chunk_size=args.chunk_size or manifest.get("chunk_size", DEFAULT_CHUNK),
            duration_s=args.duration if args.duration is not None else manifest.get(
                "duration_s"))
    except (SpecError, ConfigError) as exc:
        return fail(str(exc))
    client = None
    if args.scheduler is not None:
        try:
            from distributed import Client

            client = Client(args.scheduler, timeout="10s")
        except (OSError, TimeoutError, ValueError) as exc:
            return fail(f"--scheduler {args.scheduler}: cannot connect ({exc}); expected the "
                        "address of a running Dask scheduler, e.g. tcp://10.0.0.5:8786")
    if out is not None and args.resume is None:
        out.mkdir(parents=True, exist_ok=True)
        # The campaign's own inputs next to its chunks: --resume DIR needs nothing else.
        if spec_path.resolve() != (out / "spec.yaml").resolve():
            shutil.copyfile(spec_path, out / "spec.yaml")
        save_params(campaign.params, out / "params.yaml")
    bar = ProgressBar(campaign.samples)
    # The first Ctrl-C (or SIGTERM) asks run_campaign to stop between chunks; a second one
    # interrupts at once.
    stop = StopRequest().install()
    try:
        result = run_campaign(campaign, workers=workers, client=client, out_dir=out,
                              resume=args.resume is not None, until_ci=args.until_ci,
                              progress=bar, stop=lambda: stop.requested)
    except SpecError as exc:
        return fail(str(exc))
    except KeyboardInterrupt:
        bar.close()
        if out is None:
            print("rlg campaign: interrupted (without --out nothing was kept)", file=sys.stderr)
        else:
            kept = len(list((out / "chunks").glob("chunk_*.npz")))
            print(f"rlg campaign: interrupted; {kept} chunks of {len(campaign.chunks())} are "
                  f"in {out}: `rlg campaign --resume {out}` continues", file=sys.stderr)
        return 130
    finally:
        stop.restore()
        bar.close()
        if client is not None:
            client.close()
    config_arg = str(config) if config is not None else None
    rep = report(result, config_arg)
    if out is not None:
        from rlg_sim.studies.campaign_figures import write_outputs

        rep["files"] = [str(f) for f in write_outputs(result, rep, out)]
    if args.json:
        print(json.dumps(rep))
    else:
        _print_report(rep)
        for f in rep.get("files", []):
            print(f"wrote {f}")
    return 0
