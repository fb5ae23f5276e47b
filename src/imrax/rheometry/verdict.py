"""A fit's outcome in one verdict: converged or not, and why.

A fit's `message` joins the optimiser's own outcome (optimistix's name for it, e.g.
`successful`) with what imrax checked after it (the Gauss-Newton step left, a solve that
failed before the window's end). The optimiser can stop by its own test ("successful") on a
fit that is not converged; [`imrax.rheometry.verdict.convergence_verdict`][] says which of
the two the fit is, with the reason, so that a status line never reads `False (successful)`.
"""

from __future__ import annotations

__all__ = ["convergence_verdict"]

#: optimistix's outcomes (`imrax.rheometry.engine`), in words.
_OUTCOMES = {
    "successful": "the optimiser's stopping test passed",
    # optimistix's name for its own step budget (the fit's iterations) running out
    "nonlinear_max_steps_reached": "the iteration budget ran out (raise --max-iterations)",
    "max_steps_reached": "a linear solve ran out of steps",  # lineax's
    "nonlinear_divergence": "the optimiser diverged",
    "singular": "a linear solve was singular",
    "breakdown": "the optimiser broke down",
    "stagnation": "the optimiser stagnated",
    "nonfinite_input": "a non-finite start",
    "nonfinite": "a non-finite loss",
}


def convergence_verdict(converged: bool, message: str) -> str:
    """One verdict on a fit: `"yes: <why>"` or `"no: <why>"`.

    **Arguments:**

    - `converged`: the fit's `converged` flag (the optimiser's test passed, the
        Gauss-Newton step left is small, and every solve reached its window's end).
    - `message`: the fit's `message`.

    **Returns:**

    The verdict: for a fit that is not converged, its reasons (a failed solve, the
    optimiser's outcome, or a stall with the Gauss-Newton step left); for a converged fit,
    the optimiser's outcome and the notes of `message`.
    """
    parts = [p.strip() for p in message.split("; ") if p.strip()]
    head = parts[0] if parts else ""
    code, _, after = head.partition(" after ")
    outcome = _OUTCOMES.get(code.strip(), head)
    if after:
        outcome += f" after {after}"
    failures = [p for p in parts[1:] if "failed" in p]
    notes = [p for p in parts[1:] if p not in failures]
    if converged:
        if code.strip() == "successful" or not notes:
            return "yes: " + "; ".join([outcome, *notes])
        # converged by the Gauss-Newton step left, the optimiser's own test not reached
        return "yes: " + "; ".join([*notes, f"{outcome.split(' (')[0]} there"])
    if failures:
        reasons = failures
    elif code.strip() != "successful":
        reasons = [outcome]
    else:
        step = [n for n in notes if "Gauss-Newton step" in n]
        reasons = [
            "the optimiser stopped short of the optimum"
            + (f" ({step[0]})" if step else " (the Gauss-Newton step left is not small)")
        ]
    rest = [n for n in notes if n not in "".join(reasons)]
    return "no: " + "; ".join(reasons + rest)
