"""Is the reported covariance honest on the simulated apartment, and what sets its width?

Prints, per filter variant, the share of iterations whose true position lies inside the reported
2-sigma ellipse (an honest covariance: 86.5 %) and the mean and median NEES (honest: 3), beside the ATE.
The variants take away, one at a time, what spreads the particle cloud besides the posterior itself:

- the floor of the resampling kernel (``regeneration_sigma``, 1 cm and 0.005 rad under the copies);
- the motion model's per-step floors (``trans_floor`` 3 mm, ``rot_floor`` 2 mrad);
- the motion noise proportional to the motion (the defaults are for wheel odometry in general;
  "matched" is the simulated wheels' own noise, DEFAULT_WHEEL_NOISE, its scale errors and drift
  counted as noise);
- the likelihood's tempering (SensorModel.effective_points).

The floors also carry the filter through wheel slip (``sim export --slip``): rerun
``bench_accuracy.py --only export`` with them changed before changing a default. About 20 s per
variant on 2 cores; ``--seed`` picks another apartment and route noise (seed 0 is the demo's).

    .venv/bin/python benchmarks/bench_covariance.py [--seed 0] [--json covariance.json]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math

from rgbd_mcl.datasets.odometry import DEFAULT_WHEEL_NOISE
from rgbd_mcl.mcl.filter import FilterConfig
from rgbd_mcl.mcl.motion import MotionNoise
from rgbd_mcl.pipeline.config import LocalizerConfig
from rgbd_mcl.pipeline.simulated import RunOptions, localize_route
from rgbd_mcl.sim.world import prepare_world


def matched_motion(floors: MotionNoise) -> MotionNoise:
    """The simulated wheels' noise as a MotionNoise: each random term with its systematic one (scale or
    drift, a bias on every step) added in quadrature; the floors of ``floors``."""
    w = DEFAULT_WHEEL_NOISE
    return dataclasses.replace(floors, trans_per_m=math.hypot(w.trans_m_per_m, w.scale_translation),
                               trans_per_rad=w.trans_m_per_rad, rot_per_rad=math.hypot(w.rot_rad_per_rad, w.scale_rotation),
                               rot_per_m=math.hypot(w.rot_rad_per_m, w.drift_rad_per_m))


def variants(base: FilterConfig) -> dict[str, FilterConfig]:
    no_kernel_floor = (0.0, 0.0, 0.0)
    no_step_floors = dataclasses.replace(base.motion, trans_floor=0.0, rot_floor=0.0)
    quarter_floors = dataclasses.replace(base.motion, trans_floor=base.motion.trans_floor / 4,
                                         rot_floor=base.motion.rot_floor / 4)
    return {
        "defaults": base,
        "no kernel floor": dataclasses.replace(base, regeneration_sigma=no_kernel_floor),
        "step floors / 4": dataclasses.replace(base, motion=quarter_floors),
        "step floors / 4, no kernel floor": dataclasses.replace(base, motion=quarter_floors,
                                                                regeneration_sigma=no_kernel_floor),
        "no floors": dataclasses.replace(base, motion=no_step_floors, regeneration_sigma=no_kernel_floor),
        "matched motion, no floors": dataclasses.replace(base, motion=matched_motion(no_step_floors),
                                                         regeneration_sigma=no_kernel_floor),
        "effective_points 38": dataclasses.replace(base, sensor=dataclasses.replace(base.sensor, effective_points=38.0)),
    }


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seed", type=int, default=0, help="apartment, noise and filter seed (0: the demo's)")
    p.add_argument("--json", help="write the figures here (a new file)")
    args = p.parse_args()
    world = prepare_world(seed=args.seed, progress=False)
    rows = []
    for name, config in variants(FilterConfig(seed=args.seed)).items():
        _, s = localize_route(world, RunOptions(LocalizerConfig(config)))
        rows.append({"variant": name, **{k: s[k] for k in ("covariance_2sigma_fraction", "nees_mean", "nees_median",
                                                            "ate_rmse_m", "ate_max_m")}})
        print(f"{name:34s} inside 2-sigma {100 * s['covariance_2sigma_fraction']:5.1f} %   NEES mean "
              f"{s['nees_mean']:5.2f} median {s['nees_median']:5.2f} (honest 3)   ATE {100 * s['ate_rmse_m']:.2f} cm "
              f"(max {100 * s['ate_max_m']:.2f})", flush=True)
    if args.json:
        with open(args.json, "x") as f:
            json.dump({"seed": args.seed, "rows": rows}, f, indent=1)


if __name__ == "__main__":
    main()
