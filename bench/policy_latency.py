"""Latency of one ``Policy.act`` call (numpy runtime, one observation); prints ONE JSON object.

    .venv/bin/python bench/policy_latency.py [--policy NAME_OR_DIR] [--calls N] [--blas-threads N]

Without ``--policy`` it uses ``slung_load_accel`` from the zoo if present, else
a random 400-300 actor written to a temporary artifact by the real save function.
BLAS runs on one thread, as in the onboard daemon (:func:`policies.runtime.limit_blas_threads`);
``--blas-threads 0`` leaves numpy's default.
"""

from __future__ import annotations

import argparse
import json
import platform
import tempfile
import time
from pathlib import Path

import numpy as np
from threadpoolctl import threadpool_info

from policies.artifacts import SCHEMA_VERSION, PolicyManifest, save_artifact
from policies.runtime import Policy, limit_blas_threads, load_policy, zoo_dir


def _random_policy(tmp: Path) -> Policy:
    rng = np.random.default_rng(0)
    shapes = {"w0": (4, 400), "b0": (400,), "w1": (400, 300), "b1": (300,), "w2": (300, 1),
              "b2": (1,)}
    layers = {k: (rng.normal(0, 0.05, s)).astype(np.float32) for k, s in shapes.items()}
    manifest = PolicyManifest(
        schema_version=SCHEMA_VERSION, name="random", system="slung-load",
        action_form="acceleration", homogeneous=True,
        observation=("theta", "theta_rate_nd", "x_nd", "x_rate_nd"), action_limit_nd=0.5,
        dt_tau=0.0886, sample_period_s=None, nominal={}, validity={}, task={},
        network={"hidden": [400, 300], "activation": "relu", "output": "tanh",
                 "weights": "actor.npz"}, training={}, final_evaluation={})
    save_artifact(tmp / "random", manifest, layers)
    return load_policy(tmp / "random")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--policy", default=None)
    ap.add_argument("--calls", type=int, default=20_000)
    ap.add_argument("--blas-threads", type=int, default=1, help="0: numpy's default")
    args = ap.parse_args()
    if args.blas_threads > 0:
        limit_blas_threads(args.blas_threads)
    blas = threadpool_info()
    with tempfile.TemporaryDirectory() as tmp:
        if args.policy is not None:
            pol, name = load_policy(args.policy), args.policy
        elif (zoo_dir() / "slung_load_accel" / "manifest.yaml").is_file():
            pol, name = load_policy("slung_load_accel"), "slung_load_accel"
        else:
            pol, name = _random_policy(Path(tmp)), "random-400-300"
        rng = np.random.default_rng(1)
        obs = rng.normal(0.0, 0.5, (args.calls, pol.n_obs))
        for o in obs[:1000]:
            pol.act(o)
        dts = np.empty(args.calls)
        clock = time.perf_counter_ns
        for i, o in enumerate(obs):
            t0 = clock()
            pol.act(o)
            dts[i] = clock() - t0
    us = dts / 1e3
    print(json.dumps({"bench": "policy_latency", "policy": name, "calls": args.calls,
                      "n_obs": pol.n_obs, "median_us": round(float(np.median(us)), 2),
                      "p99_us": round(float(np.percentile(us, 99)), 2),
                      "blas_threads": [b["num_threads"] for b in blas if b["user_api"] == "blas"],
                      "numpy": np.__version__, "python": platform.python_version()}))


if __name__ == "__main__":
    main()
