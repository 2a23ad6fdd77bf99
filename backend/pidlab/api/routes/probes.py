"""``/api/probes``: the Jacobian experiment (eq. 32 or least squares); saved probes."""

from __future__ import annotations

from pidlab.api.routes._saved import Collection, saved_router
from pidlab.api.schemas import ProbeRequest, ProbeResult
from pidlab.core import jobs

router = saved_router(Collection(
    kind="probe", plural="probes", job=jobs.run_probe, request=ProbeRequest, result=ProbeResult,
    run_doc="Run the Jacobian experiment: input j pulsed at settle_time + j·spacing."))
