"""Export formats, one class per file, registered by name (``motorblocks export --format``)."""
from motorblocks.core.discover import import_all

from ._base import EXPORTERS, Exporter

import_all(__name__, __path__)  # every module here registers its format

__all__ = ["EXPORTERS", "Exporter"]
