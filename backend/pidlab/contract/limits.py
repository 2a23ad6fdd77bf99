"""Every size limit of a request, in one place: the contract and the core both import these.

They bound what one request may cost the server (memory and CPU), not what is physically
meaningful; the core's own checks (lengths against the plant, definiteness, ...) come on top.
"""

from __future__ import annotations

#: States of a custom state-space model.
MAX_STATES = 50
#: Degree of a transfer-function element's numerator or denominator.
MAX_TF_ORDER = 20
#: Delay of a transfer-function element, in samples (each sample is one shift-register state).
MAX_DELAY_SAMPLES = MAX_STATES
#: States of a transfer-function plant's realization before it is reduced to a minimal one.
MAX_UNREDUCED_STATES = 4 * MAX_STATES
#: Inputs or outputs of any plant (and so rows/columns of gains, weights, Jacobians).
MAX_SIGNALS = 10
#: Episodes of one learning session.
MAX_EPISODES = 1000
#: Repeats of a least-squares probe experiment.
MAX_REPEATS = 50
#: Markov parameters M_1…M_L of the impulse probe and the impulse-response gradient (L).
MAX_MARKOV = 200
#: Samples of one episode (or of one probe experiment).
MAX_SAMPLES = 100_000
#: Episodes × samples per episode of one session.
MAX_SESSION_SAMPLES = 20_000_000
#: Episodes of flat cost a session waits for before it stops as converged.
MAX_PATIENCE = 1000
#: Largest seed: an integer a JavaScript number holds exactly.
MAX_SEED = 2**53
#: Longest name (of a model, a signal, a scenario).
MAX_NAME = 100
#: Longest catalog plant id and parameter name.
MAX_ID = 64
#: Parameters of a catalog plant.
MAX_PARAMS = 20
#: Longest text value of a plant parameter.
MAX_TEXT = 1000
#: Longest a request may wait for a session's end (``?wait=`` of ``GET /api/sessions/{id}``
#: and ``POST /api/sessions``), in seconds: well under a client's usual read timeout (the
#: Python client's is 60 s).
MAX_READ_WAIT = 30.0

# -- grid jobs (sweeps and robustness studies, issue 11) ------------------------------
#: Grid points of one sweep (the product of its axes' lengths).
MAX_SWEEP_POINTS = 10_000
#: Axes of one sweep.
MAX_SWEEP_AXES = 8
#: Monte Carlo samples of one robustness study.
MAX_ROBUSTNESS_SAMPLES = 10_000
#: Samples × controllers × scenarios of one robustness study.
MAX_ROBUSTNESS_RUNS = 40_000
#: Controllers compared in one robustness study.
MAX_ROBUSTNESS_CONTROLLERS = 10
#: Scenarios of one robustness study.
MAX_ROBUSTNESS_SCENARIOS = 10
#: Largest relative σ of an uncertain quantity (A, B, a named plant parameter).
MAX_SIGMA = 10.0
#: Largest ± delay uncertainty, in samples (each extra sample is p states of the model).
MAX_DELAY_UNCERTAINTY = 20
