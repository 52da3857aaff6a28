"""drivetrain: design and analysis of power transmissions, from dual-clutch to magnetic gearboxes."""
from importlib.metadata import PackageNotFoundError, version as _version

try:
    __version__ = _version("drivetrain")
except PackageNotFoundError:  # running from a source tree without installation
    __version__ = "0.0.0+src"

__all__ = ["__version__"]
