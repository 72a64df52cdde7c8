"""``rangedock signing``: MAVLink 2 signing keys: install one on a vehicle.

``rangedock signing setup --connect URL --key-file FILE`` sends the key of the passphrase in
FILE (its SHA-256, as MAVProxy's 'signing setup' derives it) to the vehicle (SETUP_SIGNING, with
the timestamp from this computer's clock) and waits until the vehicle's heartbeat comes signed
with it. From then on ArduPilot ignores unsigned commands on every port but its first (USB;
SITL's first TCP port): fly it with 'rangedock fly --signing-key FILE'. SETUP_SIGNING carries
the key in the clear: install it over a link nobody else can hear (USB), never over the radio.
FILE must be readable by its owner only (chmod 600), as ssh requires of a private key.
"""

from __future__ import annotations

import argparse
import sys

from ._common import CLIError, command, exit_codes

__all__ = ["register", "run_setup"]


def register(subparsers: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = command(subparsers, "signing", __doc__, epilog=exit_codes())
    sub = p.add_subparsers(dest="signing_command", metavar="ACTION", required=True)
    s = sub.add_parser("setup", help="install a signing key on a vehicle (SETUP_SIGNING) over a trusted link",
                       description="Send the key of --key-file's passphrase to the vehicle at --connect and wait "
                       "until its heartbeat comes signed with it.",
                       epilog=exit_codes() + " Example: rangedock signing setup --connect /dev/ttyACM0,115200 "
                       "--key-file ~/.config/rangedock/signing.key")
    s.add_argument("--connect", required=True, metavar="URL",
                   help="a trusted link to the vehicle: USB (/dev/ttyACM0,115200), SITL's tcp:127.0.0.1:5760")
    s.add_argument("--key-file", required=True, metavar="FILE",
                   help="the passphrase file (its first line; readable by its owner only)")
    s.add_argument("--timeout", type=float, default=20.0, metavar="S",
                   help="wall seconds to wait for the vehicle to sign with the key (default 20)")
    s.add_argument("--connect-timeout", type=float, default=30.0, metavar="S",
                   help="wall seconds to wait for the connection and the first heartbeat (default 30)")
    s.set_defaults(func=run_setup)


def run_setup(args: argparse.Namespace) -> int:
    from ..errors import ParameterError
    from ..vehicle.connection import parse_connection
    from ..vehicle.link import MavlinkLink
    from ..vehicle.signing import SigningKey, install

    for value, flag in ((args.timeout, "--timeout"), (args.connect_timeout, "--connect-timeout")):
        if not value > 0:
            raise CLIError(f"{flag} must be a positive number of seconds, got {value:g}")
    try:
        parse_connection(args.connect)
        key = SigningKey.from_file(args.key_file)
    except ParameterError as exc:
        raise CLIError(str(exc)) from None
    link = MavlinkLink(args.connect, connect_timeout=args.connect_timeout)
    try:
        sent = install(link, key, timeout=args.timeout)
    finally:
        link.close()
    print(f"rangedock signing setup: the vehicle on {args.connect} signs with the key of {args.key_file} "
          f"({sent} SETUP_SIGNING sent); fly it with --signing-key {args.key_file}", file=sys.stderr)
    return 0
