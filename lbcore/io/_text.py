"""What the text readers share: size limits, decoding, separators and numbers."""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np

__all__ = [
    "MAX_FILE_BYTES",
    "MAX_POINTS",
    "ReadError",
    "check_size",
    "read_text",
    "detect_separator",
    "split",
    "parse_number",
]

#: Largest file any reader opens, bytes.
MAX_FILE_BYTES = 512 * 1024 * 1024

#: Largest number of samples or vertices any reader allocates.
MAX_POINTS = 20_000_000

_NUMBER = re.compile(r"^[+-]?(\d+([.,]\d*)?|[.,]\d+)([eE][+-]?\d+)?$")


class ReadError(ValueError):
    """A file that cannot be read: one line naming the file and, where known, the line."""

    def __init__(self, path: str | Path, problem: str, line: int | None = None) -> None:
        where = f"{path}, line {line}" if line is not None else f"{path}"
        super().__init__(f"{where}: {problem}")
        self.path = str(path)
        self.line = line
        self.problem = problem


def check_size(path: Path, limit: int = MAX_FILE_BYTES) -> int:
    """The file's size in bytes; raise :class:`ReadError` if missing, empty or too large."""
    try:
        size = path.stat().st_size
    except FileNotFoundError:
        raise ReadError(path, "no such file") from None
    except OSError as exc:
        raise ReadError(path, f"cannot read it ({exc.strerror or exc})") from None
    if path.is_dir():
        raise ReadError(path, "is a directory, not a file")
    if size == 0:
        raise ReadError(path, "the file is empty")
    if size > limit:
        raise ReadError(path, f"{size / 2**20:.0f} MiB is larger than the "
                              f"{limit / 2**20:.0f} MiB a surface file may have")
    return size


def read_text(path: Path, encodings: tuple[str, ...] = ("utf-8-sig", "latin-1")) -> list[str]:
    """The file's lines, decoded with the first encoding that works.

    Raises
    ------
    ReadError
        If the file is missing, too large, or binary (a NUL byte).
    """
    check_size(path)
    raw = path.read_bytes()
    if b"\x00" in raw[:65536]:
        raise ReadError(path, "this is a binary file, not text")
    for enc in encodings:
        try:
            return raw.decode(enc).splitlines()
        except UnicodeDecodeError:
            continue
    raise ReadError(path, "the text is in no known encoding")  # latin-1 always decodes


def detect_separator(lines: list[str]) -> tuple[str | None, bool]:
    """The column separator and whether the decimal mark is a comma.

    Returns
    -------
    sep : str or None
        ``";"``, a tab, ``","``, or None for runs of white space.
    decimal_comma : bool
    """
    sample = [ln for ln in lines[:200] if ln.strip() and not ln.lstrip().startswith("#")]
    text = "\n".join(sample)
    if ";" in text:
        sep: str | None = ";"
    elif "\t" in text:
        sep = "\t"
    elif "," in text:
        # "1,5 2,25 3,0": white space between numbers with decimal commas
        tokens = text.split()
        if len(sample) and all(len(ln.split()) > 1 for ln in sample) and all(
                (_NUMBER.match(t) and "." not in t) or t.lower() == "nan" for t in tokens):
            sep = None
        else:
            sep = ","
    else:
        sep = None
    if sep == ",":
        return sep, False
    decimal_comma = bool(re.search(r"\d,\d", text)) and not re.search(r"\d\.\d", text)
    return sep, decimal_comma


def split(line: str, sep: str | None) -> list[str]:
    """Cells of one line (stripped)."""
    cells = line.split(sep) if sep is not None else line.split()
    return [c.strip() for c in cells]


def parse_number(cell: str, decimal_comma: bool) -> float | None:
    """A cell's number, NaN for an empty or NaN cell, None if it is not a number."""
    c = cell.strip().strip('"')
    if c == "" or c.lower() in ("nan", "-nan", "na", "n/a"):  # also in detect_separator
        return math.nan
    if decimal_comma:
        c = c.replace(",", ".")
    if not _NUMBER.match(c):
        return None
    return float(c)


def parse_row(cells: list[str], decimal_comma: bool) -> np.ndarray | None:
    """Numbers of a row of cells, shape (n,); None if any cell is not a number."""
    out = np.empty(len(cells))
    for i, cell in enumerate(cells):
        v = parse_number(cell, decimal_comma)
        if v is None:
            return None
        out[i] = v
    return out
