"""``/api/simulations``: one closed-loop run with metrics; saved simulations."""

from __future__ import annotations

from pidlab.api.routes._saved import Collection, saved_router
from pidlab.api.schemas import SimulationRequest, SimulationResult
from pidlab.core import jobs

router = saved_router(Collection(
    kind="simulation", plural="simulations", job=jobs.run_simulation,
    request=SimulationRequest, result=SimulationResult,
    run_doc="Simulate one closed loop and measure it."))
