"""`grasp-hal eval --in-process`: the same trials, scored the same way, without the
processes: each worker process runs them on `sim_driver.loopback.Loopback`, the
driver's own core and the controller's engine on the service's lockstep path (the
service's trial to the last digit: `tests/services/test_loopback_matches_service.py`,
`tests/services/test_latency_stack.py`). For sweeps and ablations that need many
trials; what it leaves out is the transport."""

from __future__ import annotations

from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor
from typing import Any

from grasp_hal.evaluation.runner import Progress
from grasp_hal.evaluation.trials import TrialResult, TrialSpec, run_trial

_LB: dict[str, Any] = {}


class LoopbackClient:
    """The few `services.client.Client` calls `run_trial` makes, on a Loopback."""

    def __init__(self, command_latency: float, latency_jitter: float, controller_rate: float | None,
                 watchdog: float | None = None) -> None:
        from grasp_hal.control.engine import Engine
        from grasp_hal.services.loopback import Loopback, core_config
        from grasp_hal.sim_driver.driver import SimDriver

        drv = SimDriver()
        self.lb = Loopback(drv, Engine(), core_config(drv.control_period, command_latency, latency_jitter,
                                                       controller_rate, watchdog))

    def reset(self, **kwargs: Any) -> dict[str, Any]:
        return self.lb.reset(**kwargs)

    def run(self, primitive: str, params: dict[str, Any] | None = None, timeout: float = 0.0) -> dict[str, Any]:
        return self.lb.run(primitive, {"params": params or {}})

    def object_pose(self) -> dict[str, Any]:
        pos, quat = self.lb.driver.object_pose()
        return {"pos": pos, "quat": quat, "truth": self.lb.driver.trial_truth()}


def _init(command_latency: float, latency_jitter: float, controller_rate: float | None,
          watchdog: float | None) -> None:
    _LB["client"] = LoopbackClient(command_latency, latency_jitter, controller_rate, watchdog)


def _one(spec: TrialSpec) -> TrialResult:
    if spec.video:
        raise ValueError("--video-trial needs the service (sim/video): not with --in-process")
    return run_trial(_LB["client"], spec, robot="in-process")


def run_all_in_process(specs: Sequence[TrialSpec], workers: int, command_latency: float,
                       latency_jitter: float, controller_rate: float | None = None,
                       progress: Progress | None = None, watchdog: float | None = None) -> list[TrialResult]:
    """Every spec on `workers` processes; the results in the specs' order."""
    out: list[TrialResult] = []
    init = (command_latency, latency_jitter, controller_rate, watchdog)
    with ProcessPoolExecutor(workers, initializer=_init, initargs=init) as ex:
        for res in ex.map(_one, specs):
            out.append(res)
            if progress is not None:
                progress.step(res.success)
    return out
