"""Exceptions raised by nspi_sym.

Every error names the offending argument, its shape or value, and how to fix it.
"""


class NspiError(Exception):
    """Base class of every error nspi_sym raises on purpose."""


class ModelError(NspiError, ValueError):
    """A system, task map or cost expression is malformed."""


class DerivationError(NspiError, ValueError):
    """A task's terms cannot be derived on the given system (relative degree, u-dependence)."""


class ConfigError(NspiError, ValueError):
    """A controller, hierarchy, simulation or campaign argument is invalid."""


class CompileError(NspiError, RuntimeError):
    """Generating or compiling C code for a CasADi function failed."""


class CampaignError(NspiError, RuntimeError):
    """A campaign could not finish (a trial failed, a worker died); finished trials are kept."""
