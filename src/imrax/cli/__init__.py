"""The `imrax` command-line program: `imrax simulate`, `reproduce`, `fit` and `design`.

Every user error becomes a one-line message on stderr and exit status 2, never a traceback.
Building the parser imports no jax; each command imports what it needs when it runs.
"""

from ._common import UserError as UserError
from ._common import parse_assignments as parse_assignments
from ._main import build_parser as build_parser
from ._main import main as main
