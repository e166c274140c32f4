"""A secure process refuses, before it creates its participant, a certificate made for another host.

A certificate made for a process pinned to a host address (``uavtrack keystore create --address``,
``run_multihost.py --secure``) names that address (its IP subject alternative name). The profile in
``FASTRTPS_DEFAULT_PROFILES_FILE`` gives the process's certificate (``<cert_chain_file>``); when the
certificate names addresses and none is an address of this host (one it can bind), the process was
given another host's certificate (another host's env file, or a copied key): it stops with a message
saying so. TLS itself would not notice: a peer checks only that the certificate is the CA's.
"""

from __future__ import annotations

import os
import re
import socket
from pathlib import Path

PROFILE_VARIABLES = ("FASTRTPS_DEFAULT_PROFILES_FILE", "FASTDDS_DEFAULT_PROFILES_FILE")
_CERT = re.compile(r"<cert_chain_file>([^<]+)</cert_chain_file>")


def is_local_address(address: str) -> bool:
    """Whether this host (network namespace) has ``address``: a socket can bind it."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        try:
            s.bind((address, 0))
        except OSError:
            return False
    return True


def certificate_refusal(environ=os.environ) -> str | None:
    """Why this host must not use the certificate its profile names (None: it may, or no certificate)."""
    profile = next((environ[v] for v in PROFILE_VARIABLES if environ.get(v)), None)
    try:
        found = _CERT.search(Path(profile).read_text()) if profile else None
    except OSError:
        return None                       # no profile to read: Fast DDS reports that itself
    if found is None:
        return None
    from xml.sax.saxutils import unescape

    from cryptography import x509
    from cryptography.x509.oid import NameOID

    path = Path(unescape(found.group(1)))
    try:
        cert = x509.load_pem_x509_certificate(path.read_bytes())
        addresses = [str(a) for a in cert.extensions.get_extension_for_class(
            x509.SubjectAlternativeName).value.get_values_for_type(x509.IPAddress)]
    except (OSError, ValueError, x509.ExtensionNotFound):
        return None                       # unreadable, or not pinned to a host: TLS decides
    if not addresses or any(is_local_address(a) for a in addresses):
        return None
    owner = cert.subject.get_attributes_for_oid(NameOID.COMMON_NAME)
    owner = owner[0].value if owner else "another process"
    return (f"{path} is the certificate of {owner} at {', '.join(addresses)}, not an address of this host: "
            f"another host's certificate (source this host's own env file); not starting")
