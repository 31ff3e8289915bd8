"""Landings per second of `rlg campaign` on 1, 2 and all local workers and on a Dask cluster.

Run: .venv/bin/python bench/bench_campaign.py [--samples 8192] [--chunk-size 1024] [--full]

The campaign is the issue's example over the paper's gear (bench/campaign_example.yaml:
slope 0-20 degrees, friction, a gust, a deck now and then, the descent rate), five-second
landings, seeded. Each configuration runs the same samples; every run must give the same
landings (checked). The Dask figure is a LocalCluster of worker processes, one thread each,
as many as the local run it is compared with, measured once the cluster is up (its start-up
is printed apart); overhead = cluster wall / local wall - 1 (target: within 15 %).
Target: 100,000 five-second landings in under 10 minutes on this 2-core machine: the
projection from the best rate is printed, and --full runs the 100,000 (about 10 min).
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))

SPEC = Path(__file__).resolve().parent / "campaign_example.yaml"
TARGET_100K_S = 600.0
OVERHEAD_TARGET = 0.15


def _warm_kernels(params, spec) -> None:
    """Land a few, so that the compiled kernels are loaded in this process."""
    from rlg_sim.studies.campaign import prepare, run_campaign

    run_campaign(prepare(params, spec, 8, chunk_size=8), workers=1)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--samples", type=int, default=8192)
    ap.add_argument("--chunk-size", type=int, default=1024)
    ap.add_argument("--full", action="store_true", help="also run 100,000 landings locally")
    args = ap.parse_args()
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")

    from rlg_sim.params.params import load_params
    from rlg_sim.studies.campaign import prepare, run_campaign
    from rlg_sim.studies.campaign_spec import load_spec, parse_spec

    params, spec = load_params(), load_spec(SPEC)
    campaign = prepare(params, spec, args.samples, seed=1, chunk_size=args.chunk_size)
    _warm_kernels(params, spec)
    cores = os.cpu_count() or 1
    print(f"{args.samples} landings of {campaign.duration_s:g} s, chunks of "
          f"{args.chunk_size}, spec {SPEC.name}, {cores} cores")
    rates: dict[str, float] = {}
    walls: dict[int, float] = {}
    reference = None
    for workers in sorted({1, 2, cores}):
        r = run_campaign(campaign, workers=workers)
        walls[workers] = r.wall_s
        rates[f"local x{workers}"] = r.samples / r.wall_s
        if reference is None:
            reference = r.data
        else:
            assert all(np.array_equal(reference[k], r.data[k]) for k in reference)
        print(f"  local, {workers} worker{'s' if workers > 1 else ' '}  {r.wall_s:7.2f} s  "
              f"{r.samples / r.wall_s:8.1f} landings/s")

    import distributed

    n = min(2, cores)
    t0 = time.perf_counter()
    with distributed.LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                                  dashboard_address=None, host="127.0.0.1") as cluster, \
            distributed.Client(cluster) as client:
        # each worker process loads the compiled kernels once, as a long-lived cluster has
        client.run(_warm_kernels, params, spec)
        startup = time.perf_counter() - t0
        r = run_campaign(campaign, client=client)
    assert all(np.array_equal(reference[k], r.data[k]) for k in reference)
    rates[f"dask x{n}"] = r.samples / r.wall_s
    overhead = r.wall_s / walls[n] - 1.0
    print(f"  dask LocalCluster, {n} workers  {r.wall_s:7.2f} s  {r.samples / r.wall_s:8.1f} "
          f"landings/s (cluster start-up and kernel loading {startup:.1f} s, not counted)")
    print(f"cluster overhead against {n} local workers: {100 * overhead:+.1f} % (target within "
          f"{100 * OVERHEAD_TARGET:.0f} %: {'met' if overhead <= OVERHEAD_TARGET else 'NOT met'})")
    best = max(rates.values())
    projected = 100_000 / best
    print(f"100,000 landings at the best rate ({best:.1f}/s): {projected:.0f} s projected "
          f"(target under {TARGET_100K_S:.0f} s: "
          f"{'met' if projected < TARGET_100K_S else 'NOT met'})")
    # A continuous distribution on a key the plant holds per batch: a batch per landing.
    mass = parse_spec({**{d.key: d.to_yaml() for d in spec.distributions},
                       "base.mass_kg": {"uniform": [2.5, 3.5]}})
    per = prepare(params, mass, 512, seed=1, chunk_size=512)
    batched = prepare(params, spec, 512, seed=1, chunk_size=512)
    w_per = run_campaign(per, workers=1).wall_s
    w_batched = run_campaign(batched, workers=1).wall_s
    print(f"with base.mass_kg uniform (one batch per landing), 1 worker: {512 / w_per:.1f} "
          f"landings/s, {w_per / w_batched:.1f}x the batched campaign's time")
    if args.full:
        full = prepare(params, spec, 100_000, seed=1, chunk_size=2048)
        r = run_campaign(full, workers=cores)
        print(f"100,000 landings on {cores} local workers: {r.wall_s:.0f} s "
              f"({r.samples / r.wall_s:.1f} landings/s; target under {TARGET_100K_S:.0f} s: "
              f"{'met' if r.wall_s < TARGET_100K_S else 'NOT met'})")


if __name__ == "__main__":
    main()
