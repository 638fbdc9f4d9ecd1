"""``rg certs`` and ``rg up --secure DIR``: mutual TLS and the router's ACL by certificate name.

``rg certs --out DIR`` makes a CA (``DIR/ca.pem``; its key ``DIR/ca.key`` stays with the
operator) and one certificate per role, ``DIR/<role>.pem`` + ``DIR/<role>.key``, whose
common name is the role. The router's certificate is valid for ``localhost`` and 127.0.0.1.
It also writes ``DIR/<role>.json5``: a Zenoh client configuration for that role (connect to
``tls/localhost:7447`` with the role's certificate), e.g. ``rg manipulate --config
DIR/client.json5``.

The router's configuration ships in the package (``data/router_secure.json5``): TLS only,
client certificates required (mTLS), and ``access_control`` with ``default_permission:
deny`` and one policy per role, matched by the certificate's common name
(``cert_common_names``); see that file for the table. ``rg up --secure DIR`` starts the router
with it (cert paths replaced by DIR's) on ``tls/localhost:7447`` only, and every service with
its role's certificate.
"""

from __future__ import annotations

import datetime
import ipaddress
import json
import os
from importlib import resources
from pathlib import Path

from cryptography import x509
from cryptography.hazmat.primitives import hashes, serialization
from cryptography.hazmat.primitives.asymmetric import ec
from cryptography.x509.oid import ExtendedKeyUsageOID, NameOID

ROLES = ("router", "hand", "controller", "planner", "tracker", "recorder", "viewer", "client")
SERVICE_ROLES = {"sim": "hand", "hand_emulator": "hand", "hand_io": "hand", "controller": "controller",
                 "planner": "planner", "tracker": "tracker", "recorder": "recorder"}
"""The certificate each service of ``rg up`` connects with."""
LAUNCHER_ROLE = "client"
"""``rg up``'s own session (it watches the liveliness tokens) connects as a client."""
SECURE_ENDPOINT = "tls/localhost:7447"
ROUTER_HOSTS = ("localhost",)
ROUTER_IPS = ("127.0.0.1",)
VALID_DAYS = 365
CA_NAME = "Roller Grasper stack CA"
TLS = "transport/link/tls"


def router_config_template() -> Path:
    """The shipped router configuration (TLS + mTLS + ACL; cert paths under /certs)."""
    return Path(str(resources.files("rg_stack") / "data" / "router_secure.json5"))


def _key() -> ec.EllipticCurvePrivateKey:
    return ec.generate_private_key(ec.SECP256R1())


def _write_key(path: Path, key: ec.EllipticCurvePrivateKey) -> None:
    data = key.private_bytes(serialization.Encoding.PEM, serialization.PrivateFormat.PKCS8, serialization.NoEncryption())
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    with os.fdopen(fd, "wb") as f:
        f.write(data)


def _name(cn: str) -> x509.Name:
    return x509.Name([x509.NameAttribute(NameOID.ORGANIZATION_NAME, "Roller Grasper"), x509.NameAttribute(NameOID.COMMON_NAME, cn)])


def make_certs(out: Path, now: datetime.datetime | None = None, days: int = VALID_DAYS) -> list[Path]:
    """Write the CA and every role's certificate and key into ``out`` (created); return the paths.
    Refuses to overwrite an existing CA (FileExistsError): certificates of two CAs do not mix."""
    out.mkdir(parents=True, exist_ok=True)
    if (out / "ca.pem").exists():
        raise FileExistsError(f"{out / 'ca.pem'} exists: use an empty directory (or delete the old certificates)")
    now = now or datetime.datetime.now(datetime.timezone.utc)
    start, end = now - datetime.timedelta(minutes=5), now + datetime.timedelta(days=days)
    ca_key = _key()
    ca = (x509.CertificateBuilder().subject_name(_name(CA_NAME)).issuer_name(_name(CA_NAME))
          .public_key(ca_key.public_key()).serial_number(x509.random_serial_number())
          .not_valid_before(start).not_valid_after(end)
          .add_extension(x509.BasicConstraints(ca=True, path_length=0), critical=True)
          .add_extension(x509.KeyUsage(digital_signature=True, key_cert_sign=True, crl_sign=True, content_commitment=False,
                                       key_encipherment=False, data_encipherment=False, key_agreement=False,
                                       encipher_only=False, decipher_only=False), critical=True)
          .add_extension(x509.SubjectKeyIdentifier.from_public_key(ca_key.public_key()), critical=False)
          .sign(ca_key, hashes.SHA256()))
    written = [out / "ca.pem", out / "ca.key"]
    written[0].write_bytes(ca.public_bytes(serialization.Encoding.PEM))
    _write_key(written[1], ca_key)
    for role in ROLES:
        key = _key()
        b = (x509.CertificateBuilder().subject_name(_name(role)).issuer_name(ca.subject)
             .public_key(key.public_key()).serial_number(x509.random_serial_number())
             .not_valid_before(start).not_valid_after(end)
             .add_extension(x509.BasicConstraints(ca=False, path_length=None), critical=True)
             .add_extension(x509.KeyUsage(digital_signature=True, key_encipherment=False, key_cert_sign=False, crl_sign=False,
                                          content_commitment=False, data_encipherment=False, key_agreement=True,
                                          encipher_only=False, decipher_only=False), critical=True)
             .add_extension(x509.ExtendedKeyUsage([ExtendedKeyUsageOID.SERVER_AUTH, ExtendedKeyUsageOID.CLIENT_AUTH]
                                                  if role == "router" else [ExtendedKeyUsageOID.CLIENT_AUTH]), critical=False)
             .add_extension(x509.AuthorityKeyIdentifier.from_issuer_public_key(ca_key.public_key()), critical=False))
        if role == "router":
            sans = [x509.DNSName(h) for h in ROUTER_HOSTS] + [x509.IPAddress(ipaddress.ip_address(i)) for i in ROUTER_IPS]
            b = b.add_extension(x509.SubjectAlternativeName(sans), critical=False)
        cert = b.sign(ca_key, hashes.SHA256())
        pem, keyf = out / f"{role}.pem", out / f"{role}.key"
        pem.write_bytes(cert.public_bytes(serialization.Encoding.PEM))
        _write_key(keyf, key)
        written += [pem, keyf]
        if role != "router":
            conf = out / f"{role}.json5"
            conf.write_text(json.dumps(client_config_dict(out, role), indent=2) + "\n")
            written.append(conf)
    return written


def check_dir(cert_dir: Path, roles: tuple[str, ...] = ROLES) -> None:
    """Raise FileNotFoundError naming the first missing file of ``rg certs``'s output."""
    for name in ("ca.pem", *(f"{r}.{ext}" for r in roles for ext in ("pem", "key"))):
        if not (cert_dir / name).is_file():
            raise FileNotFoundError(f"{cert_dir / name} is missing: make the certificates with 'rg certs --out {cert_dir}'")


def tls_client_entries(cert_dir: Path, role: str) -> list[str]:
    """``--cfg KEY:JSON5`` entries that make a session connect with ``role``'s certificate."""
    d = cert_dir.resolve()
    return [f"{TLS}/root_ca_certificate:{json.dumps(str(d / 'ca.pem'))}",
            f"{TLS}/enable_mtls:true",
            f"{TLS}/connect_certificate:{json.dumps(str(d / f'{role}.pem'))}",
            f"{TLS}/connect_private_key:{json.dumps(str(d / f'{role}.key'))}"]


def router_entries(cert_dir: Path) -> list[str]:
    """``--cfg`` entries that point the shipped router config at ``cert_dir``'s files."""
    d = cert_dir.resolve()
    return [f"{TLS}/root_ca_certificate:{json.dumps(str(d / 'ca.pem'))}",
            f"{TLS}/listen_certificate:{json.dumps(str(d / 'router.pem'))}",
            f"{TLS}/listen_private_key:{json.dumps(str(d / 'router.key'))}"]


def client_config_dict(cert_dir: Path, role: str, endpoint: str = SECURE_ENDPOINT) -> dict:
    d = cert_dir.resolve()
    return {"mode": "client", "connect": {"endpoints": [endpoint], "timeout_ms": {"client": 10000}},
            "scouting": {"multicast": {"enabled": False}},
            "transport": {"link": {"tls": {"root_ca_certificate": str(d / "ca.pem"), "enable_mtls": True,
                                           "connect_certificate": str(d / f"{role}.pem"),
                                           "connect_private_key": str(d / f"{role}.key")}}}}
