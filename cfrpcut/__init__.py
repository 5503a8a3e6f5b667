"""cfrpcut: micro-scale orthogonal cutting of UD-CFRP with SPH and FEM."""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("cfrpcut")
except PackageNotFoundError:  # running from a source tree without installing
    __version__ = "0.0.0+unknown"
