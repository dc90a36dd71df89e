"""Numeric CSV tables with a header line: the text layer of the FRD files and the time-domain records.

``#`` starts a comment line; blank lines are skipped; the first other line is the header. Fields are
separated by commas, or by tabs when the header has no comma; a header separated by semicolons (as
European-locale spreadsheets export) is refused with a message saying so. Every message names the file
and the line (and the column).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import ValidationError
from .files import check_input_file


@dataclass(frozen=True)
class CsvTable:
    """The header and the rows of a CSV file, as text.

    Parameters
    ----------
    source : str
        The file's name, for messages.
    header : tuple of str
        The column names (stripped).
    rows : tuple of tuple of str
        The fields of every data row, each as many as the header has columns.
    lines : tuple of int
        The line number (from 1) of every row.
    """

    source: str
    header: tuple[str, ...]
    rows: tuple[tuple[str, ...], ...]
    lines: tuple[int, ...]

    def values(self) -> np.ndarray:
        """The rows as finite floats, shape (rows, columns); a field that is not a finite number is a
        one-line ``ValidationError`` naming its line and column."""
        data = np.empty((len(self.rows), len(self.header)))
        for r, fields in enumerate(self.rows):
            for c, value in enumerate(fields):
                try:
                    v = float(value)
                except ValueError:
                    raise ValidationError(f"{self.source}, line {self.lines[r]}, column {c + 1} "
                                          f"{self.header[c]!r}: not a number ({value!r})") from None
                if not math.isfinite(v):
                    raise ValidationError(f"{self.source}, line {self.lines[r]}, column {c + 1} "
                                          f"{self.header[c]!r}: NaN or inf")
                data[r, c] = v
        return data


def read_text(path) -> str:
    """The UTF-8 text of a CSV file; a binary file is a one-line ``ValidationError``."""
    check_input_file(path, "CSV file")
    try:
        text = Path(path).read_text(encoding="utf-8-sig")
    except UnicodeDecodeError as exc:
        raise ValidationError(f"{path}: not a UTF-8 text file (byte {exc.start}; a binary file?)") from None
    except OSError as exc:
        raise ValidationError(f"{path}: cannot read ({exc.strerror})") from None
    if "\0" in text:
        raise ValidationError(f"{path}: not a text file (a NUL byte at character {text.index(chr(0)) + 1}; "
                              "a binary file?)")
    return text


def read_csv_table(path, *, example: str) -> CsvTable:
    """The header and rows of the CSV file ``path``.

    Parameters
    ----------
    path : str or os.PathLike
    example : str
        A header line to show when the file has none (e.g. ``"freq_hz,vcm_re,vcm_im"``).
    """
    src = str(path)
    text = read_text(path)
    header: list[str] | None = None
    rows: list[tuple[str, ...]] = []
    lines: list[int] = []
    delim = ","
    for n, line in enumerate(text.splitlines(), start=1):
        stripped = line.strip()
        if not stripped or stripped.startswith("#"):
            continue
        if header is None:
            if ";" in stripped and "," not in stripped and "\t" not in stripped:
                raise ValidationError(
                    f"{src}, line {n}: fields are separated by commas (or tabs); this file seems to use ';' "
                    "(a European-locale export?)"
                )
            delim = "," if "," in stripped or "\t" not in stripped else "\t"
            header = [h.strip() for h in stripped.split(delim)]
            header_line = n
            continue
        fields = tuple(f.strip() for f in stripped.split(delim))
        if len(fields) != len(header):
            raise ValidationError(
                f"{src}, line {n}: {len(fields)} values, the header (line {header_line}) has {len(header)} columns"
            )
        rows.append(fields)
        lines.append(n)
    if header is None:
        raise ValidationError(f"{src}: no header line (expected e.g. '{example}')")
    return CsvTable(src, tuple(header), tuple(rows), tuple(lines))
