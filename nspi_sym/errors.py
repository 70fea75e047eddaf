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


class NspiDeprecationWarning(DeprecationWarning):
    """A deprecated spelling of nspi_sym's API was used; the message names the current one.

    A :class:`DeprecationWarning` to every filter; its own class lets a test suite turn exactly
    nspi_sym's deprecations into errors (``filterwarnings = ["error::nspi_sym.errors.NspiDeprecationWarning"]``).
    """
