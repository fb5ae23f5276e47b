from ._reproduce import CASES as CASES
from ._reproduce import FIGURES as FIGURES
from ._reproduce import N_SAVE as N_SAVE
from ._reproduce import T_END as T_END
from ._reproduce import TABLES as TABLES
from ._reproduce import __doc__ as __doc__  # noqa: F401  (the subpackage's documentation)
from ._reproduce import case_summary as case_summary
from ._reproduce import main as main
from ._reproduce import outputs as outputs
from ._reproduce import paper_times as paper_times
from ._reproduce import simulate_case as simulate_case
