"""A keystore: a certificate authority and one certificate per process, for Fast DDS's TLS.

Layout of a keystore directory::

    ca.pem                 the CA's certificate (every process verifies its peers against it)
    <name>.key, <name>.pem a process's private key (mode 0600) and certificate, signed by the CA

The CA's private key is never written: it signs the certificates and is dropped, so nobody can
issue another certificate for this keystore (a new process needs a new keystore). Keys are
ECDSA P-256, certificates valid for ``VALID_DAYS``; the certificate's common name is the
process name (``sim``, ``base_station``, ``uav1``, ``fleet1``, ``run_system``...), and a process pinned
to a host address has it as the certificate's IP subject alternative name (its host refuses another
host's certificate before it starts: ``uavtrack_msgs_py.hostcheck``).

``check_keystore`` refuses, naming the file: a missing or unparsable file, a private key
readable by anyone but its owner, a key that is not the certificate's, a certificate not
signed by ``ca.pem`` or outside its validity.
"""

from __future__ import annotations

import datetime as _dt
import os
import stat
from pathlib import Path

VALID_DAYS = 30
CA_FILE = "ca.pem"
KEY_MODE = 0o600


class KeystoreError(ValueError):
    """A keystore that cannot be used; the message names the file and what is wrong."""


def key_path(directory: Path, name: str) -> Path:
    return Path(directory) / f"{name}.key"


def cert_path(directory: Path, name: str) -> Path:
    return Path(directory) / f"{name}.pem"


def _now():
    return _dt.datetime.now(_dt.timezone.utc)


def _name(common_name: str):
    from cryptography import x509
    from cryptography.x509.oid import NameOID
    return x509.Name([x509.NameAttribute(NameOID.ORGANIZATION_NAME, "uavtrack"),
                      x509.NameAttribute(NameOID.COMMON_NAME, common_name)])


def _write_private(path: Path, data: bytes) -> None:
    """Create ``path`` with mode 0600 from the start (never briefly world-readable)."""
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, KEY_MODE)
    with os.fdopen(fd, "wb") as f:
        f.write(data)
    os.chmod(path, KEY_MODE)


def create_keystore(directory: Path, names, ca_name: str = "uavtrack CA", addresses: dict | None = None) -> Path:
    """A new CA and one key and certificate per name in ``directory`` (created, must not hold a
    ``ca.pem`` yet); ``addresses``: name -> the IPv4 address its certificate names. Returns the directory."""
    import ipaddress

    from cryptography import x509
    from cryptography.hazmat.primitives import hashes, serialization
    from cryptography.hazmat.primitives.asymmetric import ec

    directory = Path(directory)
    names = list(dict.fromkeys(names))
    for name in names:
        if not name or "/" in name or name.startswith(".") or name == "ca":
            raise KeystoreError(f"invalid process name {name!r} for a certificate")
    if (directory / CA_FILE).exists():
        raise KeystoreError(f"{directory / CA_FILE} exists: not overwriting a keystore")
    directory.mkdir(parents=True, exist_ok=True)
    start, end = _now() - _dt.timedelta(minutes=5), _now() + _dt.timedelta(days=VALID_DAYS)
    ca_key = ec.generate_private_key(ec.SECP256R1())
    ca_cert = (x509.CertificateBuilder().subject_name(_name(ca_name)).issuer_name(_name(ca_name))
               .public_key(ca_key.public_key()).serial_number(x509.random_serial_number())
               .not_valid_before(start).not_valid_after(end)
               .add_extension(x509.BasicConstraints(ca=True, path_length=0), critical=True)
               .add_extension(x509.KeyUsage(digital_signature=True, key_cert_sign=True, crl_sign=True,
                                            content_commitment=False, key_encipherment=False,
                                            data_encipherment=False, key_agreement=False,
                                            encipher_only=False, decipher_only=False), critical=True)
               .sign(ca_key, hashes.SHA256()))
    pem = serialization.Encoding.PEM
    addresses = addresses or {}
    for name in names:
        key = ec.generate_private_key(ec.SECP256R1())
        builder = (x509.CertificateBuilder().subject_name(_name(name)).issuer_name(ca_cert.subject)
                   .public_key(key.public_key()).serial_number(x509.random_serial_number())
                   .not_valid_before(start).not_valid_after(end)
                   .add_extension(x509.BasicConstraints(ca=False, path_length=None), critical=True)
                   .add_extension(x509.ExtendedKeyUsage([x509.oid.ExtendedKeyUsageOID.SERVER_AUTH,
                                                         x509.oid.ExtendedKeyUsageOID.CLIENT_AUTH]), critical=False))
        if name in addresses:
            builder = builder.add_extension(x509.SubjectAlternativeName(
                [x509.IPAddress(ipaddress.IPv4Address(addresses[name]))]), critical=False)
        cert = builder.sign(ca_key, hashes.SHA256())
        _write_private(key_path(directory, name), key.private_bytes(
            pem, serialization.PrivateFormat.PKCS8, serialization.NoEncryption()))
        cert_path(directory, name).write_bytes(cert.public_bytes(pem))
    (directory / CA_FILE).write_bytes(ca_cert.public_bytes(pem))   # last: its presence marks a complete keystore
    return directory


def _read(path: Path, what: str) -> bytes:
    if not path.is_file():
        raise KeystoreError(f"{what} {path} is missing")
    try:
        return path.read_bytes()
    except OSError as exc:
        raise KeystoreError(f"{what} {path} cannot be read: {exc.strerror}") from exc


def _load_cert(path: Path, what: str):
    from cryptography import x509
    try:
        return x509.load_pem_x509_certificate(_read(path, what))
    except ValueError as exc:
        raise KeystoreError(f"{what} {path} is not a PEM certificate ({exc})") from exc


def check_keystore(directory: Path, names) -> Path:
    """Every named process's key and certificate in ``directory`` is usable (KeystoreError otherwise)."""
    from cryptography.exceptions import InvalidSignature
    from cryptography.hazmat.primitives import serialization

    directory = Path(directory)
    if not directory.is_dir():
        raise KeystoreError(f"keystore {directory} is not a directory")
    ca = _load_cert(directory / CA_FILE, "CA certificate")
    now = _now()
    for name in names:
        kpath, cpath = key_path(directory, name), cert_path(directory, name)
        cert = _load_cert(cpath, f"certificate of {name}")
        data = _read(kpath, f"private key of {name}")
        mode = stat.S_IMODE(kpath.stat().st_mode)
        if mode & 0o077:
            raise KeystoreError(f"private key of {name} {kpath} has mode {mode:04o}: it must be readable by its "
                                f"owner only (chmod 600 {kpath})")
        try:
            key = serialization.load_pem_private_key(data, password=None)
        except (ValueError, TypeError) as exc:
            raise KeystoreError(f"private key of {name} {kpath} cannot be loaded (not an unencrypted PEM key: "
                                f"{exc})") from exc
        if key.public_key().public_numbers() != cert.public_key().public_numbers():
            raise KeystoreError(f"private key of {name} {kpath} does not belong to its certificate {cpath}")
        try:
            cert.verify_directly_issued_by(ca)
        except (ValueError, TypeError, InvalidSignature) as exc:
            raise KeystoreError(f"certificate of {name} {cpath} is not signed by the CA {directory / CA_FILE}") \
                from exc
        if not cert.not_valid_before_utc <= now <= cert.not_valid_after_utc:
            raise KeystoreError(f"certificate of {name} {cpath} is not valid now (valid "
                                f"{cert.not_valid_before_utc:%Y-%m-%d %H:%M} to {cert.not_valid_after_utc:%Y-%m-%d %H:%M} UTC)")
    return directory
