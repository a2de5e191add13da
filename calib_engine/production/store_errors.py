"""The record store's errors, and a store URL without its password for their messages.

Apart from the store and its back ends so both raise the same three kinds: ``StoreError`` (not
opened, reached or written), ``StoreDamaged`` (unreadable input, exit 2) and ``StoreReadOnly``.
"""

from __future__ import annotations

from urllib.parse import urlsplit

from calib_engine.support.errors import InputError


class StoreError(OSError):
    """The store could not be opened, reached or written; the message says which and what to do."""


class StoreDamaged(StoreError, InputError):
    """The store's file, or the record a question is about, cannot be read: unreadable input
    (exit 2), named with what is wrong; nothing is answered from another record instead."""


class StoreReadOnly(StoreError):
    """The store can be read but not written (a read-only mount or file)."""


def display_url(url: str) -> str:
    """``url`` without its password, for messages."""
    parts = urlsplit(url)
    if parts.password:
        netloc = parts.netloc.replace(":" + parts.password + "@", ":***@")
        return parts._replace(netloc=netloc).geturl()
    return url


