"""pidlab's compiled engine: one closed-loop episode of plant + controller (+ learning).

Read it in this order (file names follow the paper's structure):

    arguments.py  what an episode is given: NamedTuples of arrays (the plant, the
                  signals, the control law, the learning law, the guard's limits, the
                  conventions, the working gains) and the EpisodeStatus codes
    equations.py  the paper's equations, one small compiled helper per group:
                  measurement and guard, errors, cost (eqs. 23-25), learning
                  (eqs. 27, 29, 31), control law with saturation (eq. 22), actuator
    dynamics.py   how plants plug in: a NamedTuple of parameters and a compiled step
                  registered for it (x⁺ = Φx + Γu here; nonlinear plants beside the plant)
    loop.py       run_episode: the sample loop calling the above, compiled per dynamics
    display.py    an episode's signals at a plot's samples, in single precision (frames)

numba compiles it (``cache=True`` keeps the machine code on disk, ``nogil=True`` lets
sessions run in parallel threads). Dimensions are tiny (n ≤ 50, p, q ≤ 10), so explicit
loops beat numpy calls. ``pidlab.core.simulate`` is the caller that builds the arguments.
"""

from pidlab.core.engine.arguments import (
    ControlLaw,
    Conventions,
    DelayedLearning,
    EpisodeStatus,
    Learning,
    Limits,
    PlantArrays,
    Record,
    Signals,
    WorkingGains,
)
from pidlab.core.engine.dynamics import LinearDynamics, register_dynamics
from pidlab.core.engine.loop import EpisodeLoop, all_finite, run_episode

__all__ = [
    "ControlLaw",
    "Conventions",
    "DelayedLearning",
    "EpisodeLoop",
    "EpisodeStatus",
    "Learning",
    "Limits",
    "LinearDynamics",
    "PlantArrays",
    "Record",
    "Signals",
    "WorkingGains",
    "all_finite",
    "register_dynamics",
    "run_episode",
]
