"""Far-field driving pressure."""

from ._base import AbstractForcing as AbstractForcing
from ._histotripsy import HistotripsyPulse as HistotripsyPulse
from ._none import NoForcing as NoForcing
from ._tabulated import TabulatedForcing as TabulatedForcing
