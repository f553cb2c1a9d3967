"""Is the reported covariance honest on the simulated 20 m route, and what sets its width?

Prints, per filter variant, the share of iterations whose true position lies inside the reported
2-sigma ellipse (an honest covariance: 86.5 %) and the mean and median NEES (honest: 3). The variants
change what spreads the particle cloud: the regeneration noise, the likelihood's tempering
(SensorModel.effective_points: log-likelihoods are scaled by effective_points / |Z'|), the motion noise
and the resampling scheme. About 15 s per variant on 2 cores.
"""

from __future__ import annotations

import dataclasses

from rgbd_mcl.mcl.filter import FilterConfig
from rgbd_mcl.mcl.motion import MotionNoise
from rgbd_mcl.pipeline.simulated import RunOptions, localize_route
from rgbd_mcl.sim.world import prepare_world


def main() -> None:
    world = prepare_world(seed=0, progress=False)
    base = FilterConfig()
    motion = base.motion
    variants = {
        "default (effective_points 30)": base,
        "regeneration noise / 4": dataclasses.replace(base, regeneration_sigma=(0.0025, 0.0025, 0.00125)),
        "motion noise / 2": dataclasses.replace(base, motion=MotionNoise(
            *(getattr(motion, f.name) / 2 for f in dataclasses.fields(motion)))),
        "systematic resampling": dataclasses.replace(base, resampling="systematic"),
    }
    for points in (100, 150, 10**6):
        variants[f"effective_points {points:g}"] = dataclasses.replace(
            base, sensor=dataclasses.replace(base.sensor, effective_points=points))
    for name, config in variants.items():
        _, s = localize_route(world, RunOptions(filter=config))
        print(f"{name:30s} inside 2-sigma {100 * s['covariance_2sigma_fraction']:5.1f} %   NEES mean "
              f"{s['nees_mean']:10.2f} median {s['nees_median']:5.2f} (honest 3)   ATE {100 * s['ate_rmse_m']:.2f} cm",
              flush=True)


if __name__ == "__main__":
    main()
