"""Runner overhead: the worker thread, bounded queue and hooks per layer (medians of 5 runs).

Uses the kit's ``box`` technology (almost no planning work) on 10,000 layers, so the
difference between planning alone and a full ``execute`` is the pipeline's own cost.
"""

from __future__ import annotations

import statistics
import time

from lipro_core import profiles, runner
from lipro_core.testing import RecordingSink, cube_model, installed
from lipro_core.testing.box import BoxTechnology, box_plugin

RUNS = 5


def median_time(fn) -> float:
    times = []
    for _ in range(RUNS):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def main() -> None:
    with installed(box_plugin, "box"):
        tech = BoxTechnology()
        settings = profiles.resolve(tech, None, ["layer_height=0.01"])
        model = runner.place(cube_model((10, 10, 100)), tech.build_volume(settings))
        job = tech.start(model, settings)
        n = job.layer_count

        def plan_only():
            for _ in job.plan():
                pass

        def pipeline():
            RecordingSink.instances.clear()
            sink = RecordingSink("bench", tech, settings, model)
            runner.execute(runner.Run(job, range(n), sink))

        t_plan, t_run = median_time(plan_only), median_time(pipeline)
    print(f"layers: {n}")
    print(f"plan only:        {t_plan * 1e3:8.1f} ms  ({t_plan / n * 1e6:6.1f} us/layer)")
    print(f"plan -> sink:     {t_run * 1e3:8.1f} ms  ({t_run / n * 1e6:6.1f} us/layer)")
    print(f"runner overhead:  {(t_run - t_plan) / n * 1e6:6.1f} us/layer (median of {RUNS})")


if __name__ == "__main__":
    main()
