"""Who published a sample: an HMAC tag in the Zenoh attachment under the stack's secret.

Zenoh itself does not say which session published a sample, and whatever a publisher puts in
the sample (``source_info``, the payload's ``source`` field) it can fake. So every service of a
stack that holds the *stack key* tags each put with

    attachment = b"rg1:" + <service name> + b":" + hex(HMAC-SHA256(key, <service> NUL <key> NUL <payload>))

and a consumer that must know where a sample came from (the controller, for
``state/object_pose``) accepts it only when the tag verifies and the named service is one it
trusts. A stranger on the network without the key can publish on the key-expression, but
the controller ignores it.

The key is 32 random bytes, given to the services as hex in ``$RG_STACK_KEY`` or in the file
named by ``$RG_STACK_KEY_FILE`` (what ``rg up`` does: a fresh key per run, file mode 0600).
Without a key a service neither tags nor checks (a service run alone, a test), and says so.
Every process holding the key is trusted alike: the key protects against the network, not
against local processes of the same user; across machines use ``rg up --secure`` (mTLS and
the router's ACL by certificate, ``deploy/zenoh-secure.json5``).
"""

from __future__ import annotations

import hashlib
import hmac
import os
import secrets

ENV_KEY = "RG_STACK_KEY"
ENV_KEY_FILE = "RG_STACK_KEY_FILE"
KEY_BYTES = 32
TAG_PREFIX = b"rg1:"
MAX_SERVICE_CHARS = 64


class StackKeyError(ValueError):
    """The configured stack key is unusable (not hex, too short, unreadable file)."""


def new_key() -> bytes:
    return secrets.token_bytes(KEY_BYTES)


def write_key_file(path: str, key: bytes) -> None:
    """Write ``key`` as hex to a new file readable by its owner only."""
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
    with os.fdopen(fd, "w") as f:
        f.write(key.hex())


def _parse(text: str, where: str) -> bytes:
    try:
        key = bytes.fromhex(text.strip())
    except ValueError:
        raise StackKeyError(f"{where}: the stack key must be hex") from None
    if len(key) < 16:
        raise StackKeyError(f"{where}: the stack key must be at least 16 bytes (32 hex digits), got {len(key)}")
    return key


def load_key(env: dict[str, str] | None = None) -> bytes | None:
    """The stack key from ``$RG_STACK_KEY`` (hex) or ``$RG_STACK_KEY_FILE``; None when neither is set."""
    env = os.environ if env is None else env
    if env.get(ENV_KEY):
        return _parse(env[ENV_KEY], f"${ENV_KEY}")
    path = env.get(ENV_KEY_FILE)
    if path:
        try:
            with open(path) as f:
                return _parse(f.read(), path)
        except OSError as e:
            raise StackKeyError(f"${ENV_KEY_FILE}={path}: {e.strerror}") from None
    return None


def _mac(key: bytes, service: bytes, key_expr: str, payload: bytes) -> bytes:
    return hmac.new(key, service + b"\0" + key_expr.encode() + b"\0" + payload, hashlib.sha256).hexdigest().encode()


def sign(key: bytes, service: str, key_expr: str, payload: bytes) -> bytes:
    """The attachment that says ``service`` published ``payload`` on ``key_expr``."""
    name = service.encode()
    return TAG_PREFIX + name + b":" + _mac(key, name, key_expr, payload)


def verify(key: bytes, attachment: bytes | None, key_expr: str, payload: bytes) -> str | None:
    """The publishing service's name when ``attachment`` is a valid tag of this sample, else None."""
    if not attachment or not attachment.startswith(TAG_PREFIX):
        return None
    name, sep, tag = attachment[len(TAG_PREFIX):].rpartition(b":")
    if not sep or not name or len(name) > MAX_SERVICE_CHARS:
        return None
    if not hmac.compare_digest(tag, _mac(key, name, key_expr, payload)):
        return None
    try:
        return name.decode()
    except UnicodeDecodeError:
        return None
