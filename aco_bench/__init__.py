"""aco-bench: does a pretrained visual encoder make downstream driving policies learn better?"""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("aco-bench")
except PackageNotFoundError:  # running from a source tree that was not installed
    __version__ = "0.0.0+source"
