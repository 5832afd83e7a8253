"""Reading a text file of bounded size (a scenario, a study, a recording).

A path may name something endless (``/dev/zero``, a named pipe) or a file far larger than
any such document; reading it whole would exhaust the memory before the parser could say
what is wrong. :func:`read_text_limited` reads at most ``limit`` bytes and refuses more.
"""

from __future__ import annotations

import os

__all__ = ["FileTooLarge", "read_text_limited"]


class FileTooLarge(OSError):
    """A file holds more than the limit its kind of document allows."""


def read_text_limited(path: str | os.PathLike[str], limit: int, encoding: str = "utf-8") -> str:
    """The text of ``path``, decoded, if it holds at most ``limit`` bytes.

    Raises:
        FileTooLarge: The file holds more than ``limit`` bytes (an ``OSError``).
        OSError: It cannot be read.
        UnicodeDecodeError: It is not text in ``encoding``.
    """
    with open(path, "rb") as fh:
        data = fh.read(limit + 1)
    if len(data) > limit:
        raise FileTooLarge(f"{os.fspath(path)}: holds more than {limit // 1_000_000} MB")
    return data.decode(encoding)
