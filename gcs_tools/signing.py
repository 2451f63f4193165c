"""MAVLink 2 signing for the ``sitl`` ground tools: the one ``--signing-key FILE`` option and its environment variable.

Every tool that talks MAVLink to the vehicle (``sitl arm | disarm | takeoff | land | rtl | mode``, ``sitl mission``)
and ``sitl up`` (which hands the file to the autopilot) takes ``--signing-key FILE``, or the file named by
``SITL_SIGNING_KEY``. The file is the vehicle's (:mod:`sitl_common.mavlink_signing`: a passphrase, or 64 hex
digits); with it the tool signs what it sends (docs/security.md).
"""

from __future__ import annotations

import argparse
import os

from sitl_common.config import ConfigError
from sitl_common.mavlink_signing import read_key_file

SIGNING_ENV = "SITL_SIGNING_KEY"


def add_signing_argument(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--signing-key", metavar="FILE", default=None,
                        help=f"MAVLink 2 signing key file (a passphrase or 64 hex digits; default ${SIGNING_ENV} "
                             f"if set): sign what is sent, as the vehicle's key requires")


def signing_key_file(args: argparse.Namespace) -> str | None:
    """The key file named by ``--signing-key`` or ``$SITL_SIGNING_KEY`` (None: no signing)."""
    return getattr(args, "signing_key", None) or os.environ.get(SIGNING_ENV) or None


def signing_key(args: argparse.Namespace) -> bytes | None:
    """The 32-byte key of the tool's key file, None without one; ConfigError (one line: `sitl` exits 2) if it
    cannot be read."""
    path = signing_key_file(args)
    try:
        return None if path is None else read_key_file(path)
    except ValueError as exc:
        raise ConfigError(f"--signing-key: {exc}") from None


def setup_signing(conn, key: bytes | None) -> None:
    """Sign everything a pymavlink connection sends with ``key`` (nothing without one); unsigned input is
    still read (the vehicle signs its own once it has the key)."""
    if key is not None:
        conn.setup_signing(key, sign_outgoing=True, allow_unsigned_callback=lambda mav, msg_id: True)


__all__ = ["SIGNING_ENV", "add_signing_argument", "signing_key_file", "signing_key", "setup_signing"]
