"""Former home of the modelinput importer, kept so existing imports work: see
:mod:`morphofold.io.tissuefolding`."""

from morphofold.io.tissuefolding import *  # noqa: F401,F403
from morphofold.io.tissuefolding import __all__  # noqa: F401
