"""Why an iterative routine stopped: the result code beside each result's reason.

As optimistix's and diffrax's `RESULTS`: a result holds `result`, one of these codes, for
programs to branch on, and `reason`, the sentence for people.
"""

import enum

import optimistix as optx

__all__ = ["RESULTS"]


class RESULTS(enum.Enum):
    """How a fit or a design ended.

    - `successful`: it converged (a fit: its tolerances met; a design: it ran its steps).
    - `max_steps_reached`: it stopped at `max_steps` before converging.
    - `nonfinite`: the loss or its gradient became NaN or infinite (a simulation failed at
      the parameters tried).
    - `stalled`: no step improves the objective any more, before the tolerances are met.
    - `solver_failed`: another failure the solver reported; `reason` says which.
    """

    successful = "successful"
    max_steps_reached = "max_steps_reached"
    nonfinite = "nonfinite"
    stalled = "stalled"
    solver_failed = "solver_failed"

    def __str__(self) -> str:
        return self.value


def from_optimistix(result) -> RESULTS:
    """The code of an optimistix result."""
    codes = (  # pairs: optimistix's items are not hashable
        (optx.RESULTS.successful, RESULTS.successful),
        (optx.RESULTS.nonlinear_max_steps_reached, RESULTS.max_steps_reached),
        (optx.RESULTS.max_steps_reached, RESULTS.max_steps_reached),
        (optx.RESULTS.nonfinite, RESULTS.nonfinite),
        (optx.RESULTS.nonfinite_input, RESULTS.nonfinite),
        (optx.RESULTS.nonlinear_divergence, RESULTS.stalled),
        (optx.RESULTS.stagnation, RESULTS.stalled),
    )
    for item, code in codes:
        if bool(result == item):
            return code
    return RESULTS.solver_failed
