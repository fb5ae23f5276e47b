"""The program cache: exported programs and compiled code kept between processes.

See [`imrax.cache.enable`][] and the module documentation of `imrax._cache`.
"""

from ._cache import ENV_DIR as ENV_DIR
from ._cache import ENV_DISABLE as ENV_DISABLE
from ._cache import clear as clear
from ._cache import default_dir as default_dir
from ._cache import directory as directory
from ._cache import disable as disable
from ._cache import disabled_by_environment as disabled_by_environment
from ._cache import enable as enable
from ._cache import fingerprint as fingerprint
from ._cache import forget as forget
from ._cache import stats as stats
