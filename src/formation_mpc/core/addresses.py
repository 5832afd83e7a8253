"""Checks of network addresses given as text (a zenoh endpoint's or a Dask scheduler's host)."""

from __future__ import annotations

import ipaddress
import re

__all__ = ["dotted_host_problem"]


def dotted_host_problem(host: str) -> str | None:
    """For a host of digits and dots: ``""`` if it is an IPv4 address, else what is wrong.

    ``None`` for any other host (a name, an IPv6 address), which this does not judge.
    """
    if not re.fullmatch(r"[0-9.]+", host):
        return None
    try:
        ipaddress.IPv4Address(host)
    except ValueError:
        return f"{host} is not an IPv4 address"
    return ""
