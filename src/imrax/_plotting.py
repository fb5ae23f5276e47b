"""matplotlib is an optional extra (`pip install 'imrax[plot]'`): what draws asks for it here."""

from __future__ import annotations


def require_matplotlib(what: str):
    """`matplotlib`, imported; or an `ImportError` saying that `what` needs it and how to
    install it."""
    try:
        import matplotlib
    except ImportError:
        raise ImportError(
            f"{what} draws with matplotlib, which is not installed: pip install 'imrax[plot]' "
            "(or pip install matplotlib)."
        ) from None
    return matplotlib
