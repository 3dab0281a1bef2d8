"""The one place rerun-sdk is imported, with an error that names the extra to install."""

from __future__ import annotations

from types import ModuleType

RRD_NAME = "run.rrd"  # the recording inside a record folder
APPLICATION_ID = "adqn"  # the Rerun application the viewer groups recordings under
INSTALL_HINT = "pip install 'adqn[view]' (rerun-sdk)"


class ViewerUnavailableError(ImportError):
    """rerun-sdk is not installed, so no ``.rrd`` can be written or opened."""


def import_rerun() -> ModuleType:
    """The ``rerun`` module.

    Raises:
        ViewerUnavailableError: if rerun-sdk is not installed; the message says how to install it.
    """
    try:
        import rerun
    except ImportError as err:
        raise ViewerUnavailableError(f"Rerun recordings (.rrd) need rerun-sdk: {INSTALL_HINT}") from err
    return rerun
