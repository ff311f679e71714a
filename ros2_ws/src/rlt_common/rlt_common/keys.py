"""The run key (``rlt keygen``): 256 random bits in a file readable by its owner only, shared by the graph's
authentication (:mod:`rlt_common.graphauth`) and the controller link's (``rlt_actuator_sim.linkauth``); and the
replay window both use to refuse a message seen before.
"""

from __future__ import annotations

import os
import secrets
import stat
from pathlib import Path

from rlt_common.errors import ConfigError

KEY_BYTES = 32   #: the run key: 256 random bits


def generate_key_file(path: Path, force: bool = False) -> None:
    """Write a new random key to ``path`` (64 hex digits and a newline), readable by its owner only (0600).

    Raises:
        ConfigError: If ``path`` exists (and not ``force``) or cannot be written.
    """
    flags = os.O_WRONLY | os.O_CREAT | (os.O_TRUNC if force else os.O_EXCL)
    try:
        fd = os.open(path, flags, 0o600)
    except FileExistsError:
        raise ConfigError(str(path), '', 'exists; a key is never overwritten (remove it first, or --force)') from None
    except OSError as exc:
        raise ConfigError(str(path), '', f'cannot write the key: {exc.strerror}') from None
    with os.fdopen(fd, 'w') as f:
        os.fchmod(f.fileno(), 0o600)  # also when an existing file was replaced with --force
        f.write(secrets.token_hex(KEY_BYTES) + '\n')


def read_key_file(path: Path) -> bytes:
    """The lab key in ``path``.

    Raises:
        ConfigError: One line naming the file: missing, readable or writable by group or others (as ssh
            refuses such a key), or not 64 hex digits.
    """
    try:
        st = path.stat()
        text = path.read_text(encoding='ascii', errors='replace').strip()
    except OSError as exc:
        raise ConfigError(str(path), '', f'cannot read the key file: {exc.strerror}') from None
    if not stat.S_ISREG(st.st_mode):
        raise ConfigError(str(path), '', 'the key file is not a regular file')
    if st.st_mode & 0o077:
        raise ConfigError(str(path), '', f'the key file is open to others (mode {stat.S_IMODE(st.st_mode):04o}); '
                                         f'chmod 600 {path}')
    try:
        key = bytes.fromhex(text)
    except ValueError:
        key = b''
    if len(key) != KEY_BYTES:
        raise ConfigError(str(path), '', f'not a key: {2 * KEY_BYTES} hex digits expected (make one with rlt keygen)')
    return key


class ReplayWindow:
    """Refuses a sequence number seen before, or older than the newest by ``size`` or more (as IPsec does), so a
    datagram recorded earlier in the session cannot be played again; reordering within the window is accepted.

    Args:
        size: Sequence numbers behind the newest that are still accepted once each.
    """

    def __init__(self, size: int = 1024) -> None:
        self.size = size
        self.reset()

    def reset(self) -> None:
        self.highest = -1
        self._bits = 0  # bit i: highest - i was seen

    def accept(self, seq: int) -> str:
        """Enter ``seq``: ``'new'`` (accept it), ``'repeated'`` (seen within the window: a network duplicate or
        a replay, dropped either way) or ``'replayed'`` (older than the window: no network keeps a datagram
        that long)."""
        if seq > self.highest:
            shift = seq - self.highest
            self._bits = ((self._bits << shift) | 1) & ((1 << self.size) - 1) if shift < self.size else 1
            self.highest = seq
            return 'new'
        back = self.highest - seq
        if back >= self.size:
            return 'replayed'
        if self._bits >> back & 1:
            return 'repeated'
        self._bits |= 1 << back
        return 'new'
