"""CSV text that a spreadsheet opens as data, never as a formula (CSV injection).

Subject names, condition labels and file names are the users'; a cell beginning with ``=``,
``+``, ``-``, ``@``, a tab or a carriage return is run as a formula by Excel, LibreOffice and
Google Sheets (``=HYPERLINK(...)``, DDE).  OWASP's remedy: such a text cell gets a leading
single quote, which the spreadsheet shows as text.  Numbers are left as they are: a negative
number is a number, not a formula.
"""

from __future__ import annotations

import csv
import io
from collections.abc import Iterable, Mapping, Sequence
from typing import Any

FORMULA_START = ("=", "+", "-", "@", "\t", "\r")


def spreadsheet_safe(value: Any) -> Any:
    """``value``, with a leading ``'`` if it is text a spreadsheet would read as a formula."""
    if isinstance(value, str) and value.startswith(FORMULA_START):
        return "'" + value
    return value


def csv_text(header: Sequence[Any], rows: Iterable[Sequence[Any]]) -> str:
    """A CSV table (header row first), every text cell :func:`spreadsheet_safe`.  Lines end in
    CRLF (RFC 4180): the writer then quotes a cell holding a CR as well as one holding a LF
    (with LF endings a bare CR went out unquoted and broke the row)."""
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\r\n")
    writer.writerow([spreadsheet_safe(v) for v in header])
    writer.writerows([spreadsheet_safe(v) for v in row] for row in rows)
    return buf.getvalue()


def csv_records(columns: Sequence[str], records: Iterable[Mapping[str, Any]]) -> str:
    """Records as a CSV table of ``columns`` (a key a record lacks: an empty cell)."""
    return csv_text(columns, ([record.get(c) for c in columns] for record in records))
