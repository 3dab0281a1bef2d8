"""PyBullet's native chatter kept off the terminal: the build-time banner printed by the C extension when
it is imported, and the lines its ``connect`` writes (GUI and EGL modes).

They come from C ``printf``, below Python's ``sys.stdout``, so :func:`quiet_native_output` redirects the
file descriptors themselves for the duration of the block. What the block wrote to stderr comes back
afterwards, less the banner, so errors stay visible; what it wrote to stdout goes to the debug log.
"""

from __future__ import annotations

import ctypes
import logging
import os
import re
import sys
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager, suppress
from typing import IO

logger = logging.getLogger(__name__)

BANNER = re.compile(rb"^pybullet build time: .*$\n?", re.MULTILINE)


@contextmanager
def quiet_native_output() -> Iterator[None]:
    """Hide native stdout (logged at debug level) and PyBullet's banner on stderr during the block."""
    try:
        saved_out, saved_err = os.dup(1), os.dup(2)
    except OSError:  # no file descriptors to redirect (an embedding host closed them): nothing to hide
        yield
        return
    sys.stdout.flush()
    sys.stderr.flush()
    with tempfile.TemporaryFile() as out, tempfile.TemporaryFile() as err:
        os.dup2(out.fileno(), 1)
        os.dup2(err.fileno(), 2)
        try:
            yield
        finally:
            _flush_c_stdio()
            os.dup2(saved_out, 1)
            os.dup2(saved_err, 2)
            os.close(saved_out)
            os.close(saved_err)
            _replay(out, err)


def _flush_c_stdio() -> None:
    # C stdio buffers stdout when it is not a terminal; flush it into the temporary file, not later.
    with suppress(OSError, AttributeError):
        ctypes.CDLL(None).fflush(None)


def _replay(out: IO[bytes], err: IO[bytes]) -> None:
    out.seek(0)
    err.seek(0)
    for line in out.read().decode(errors="replace").splitlines():
        if line.strip():
            logger.debug("pybullet: %s", line)
    rest = BANNER.sub(b"", err.read())
    if rest:
        sys.stderr.write(rest.decode(errors="replace"))
        sys.stderr.flush()
