"""What the built FMUs and the SSP exports share: the SI unit table and the generation time.

One table and one clock, so that the ``UnitDefinitions`` of a modelDescription.xml and the
``ssc:Units`` of an SSP export agree, and so that both files are reproducible: the same
sources give the same bytes.

* ``BASE_UNITS``: the SI base units an FMI ``BaseUnit`` element can carry, in FMI order.
* ``SYMBOLS``: the unit symbols a unit string may combine, as base-unit exponents.
* ``base_unit_exponents(unit)``: the exponents of a unit string such as ``"m/s2"``.
* ``generation_time(repository)``: the ``generationDateAndTime`` both files carry.
"""
from __future__ import annotations

import datetime
import os
import re
import subprocess
from pathlib import Path

__all__ = ["BASE_UNITS", "SYMBOLS", "FALLBACK_EPOCH", "base_unit_exponents", "generation_time"]

BASE_UNITS = ("kg", "m", "s", "A", "K", "mol", "cd", "rad")
SYMBOLS: dict[str, dict[str, int]] = {
    "kg": {"kg": 1}, "m": {"m": 1}, "s": {"s": 1}, "A": {"A": 1}, "K": {"K": 1},
    "mol": {"mol": 1}, "cd": {"cd": 1}, "rad": {"rad": 1},
    "N": {"kg": 1, "m": 1, "s": -2},
    "Hz": {"s": -1},
    "J": {"kg": 1, "m": 2, "s": -2},
    "W": {"kg": 1, "m": 2, "s": -3},
    "Pa": {"kg": 1, "m": -1, "s": -2},
}
# Used when neither SOURCE_DATE_EPOCH nor a git commit time is available.
FALLBACK_EPOCH = 946684800  # 2000-01-01T00:00:00Z

_FACTOR = re.compile(r"([A-Za-z]+)(-?\d+)?")


def base_unit_exponents(unit: str) -> dict[str, int]:
    """SI base-unit exponents of a unit string.

    Parameters
    ----------
    unit : str
        ``numerator[/denominator]``, each a ``.``-separated product of ``SYMBOLS`` with an
        optional integer exponent (``"m/s2"``, ``"N.m.s"``, ``"kg.m2"``); the numerator may
        be ``1`` (``"1/s"``).

    Returns
    -------
    dict of str to int
        Non-zero exponents by base unit, e.g. ``{"m": 1, "s": -2}`` for ``"m/s2"``.

    Raises
    ------
    ValueError
        If the string does not follow the grammar or uses an unknown symbol.
    """
    numerator, _, denominator = unit.partition("/")
    if "/" in denominator:
        raise ValueError(f"unit {unit!r} has more than one '/'")
    exponents: dict[str, int] = {}
    for part, sign in ((numerator, 1), (denominator, -1)):
        if sign == -1 and not denominator:
            continue
        if part == "1" and sign == 1:
            continue
        for factor in part.split("."):
            match = _FACTOR.fullmatch(factor)
            if match is None or match.group(1) not in SYMBOLS:
                raise ValueError(f"unit {unit!r}: cannot read {factor!r} (known symbols: {', '.join(SYMBOLS)})")
            power = int(match.group(2) or 1) * sign
            for base, exponent in SYMBOLS[match.group(1)].items():
                exponents[base] = exponents.get(base, 0) + exponent * power
    return {base: exponent for base, exponent in exponents.items() if exponent}


def generation_time(repository: Path | None = None) -> str:
    """The ``generationDateAndTime`` of an FMU or an SSP export, reproducibly.

    Parameters
    ----------
    repository : pathlib.Path, optional
        A folder inside a git checkout whose HEAD commit time is used when
        ``SOURCE_DATE_EPOCH`` is not set. None, or a folder outside git (an installed
        package), falls through to ``FALLBACK_EPOCH``.

    Returns
    -------
    str
        ISO 8601 UTC time to the second, e.g. ``"2026-12-15T10:00:00Z"``: from the
        ``SOURCE_DATE_EPOCH`` environment variable, else from the commit time of git HEAD,
        else ``FALLBACK_EPOCH``. Never the current time.
    """
    epoch = os.environ.get("SOURCE_DATE_EPOCH")
    seconds = int(epoch) if epoch and epoch.strip().isdigit() else None
    if seconds is None and repository is not None:
        try:
            result = subprocess.run(["git", "-C", str(repository), "log", "-1", "--format=%ct", "HEAD"],
                                    capture_output=True, text=True, timeout=10, check=False)
            if result.returncode == 0 and result.stdout.strip().isdigit():
                seconds = int(result.stdout.strip())
        except (OSError, subprocess.SubprocessError):
            pass
    if seconds is None:
        seconds = FALLBACK_EPOCH
    stamp = datetime.datetime.fromtimestamp(seconds, tz=datetime.timezone.utc)
    return stamp.strftime("%Y-%m-%dT%H:%M:%SZ")
