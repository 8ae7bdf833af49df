"""Reference profiles given by name, by dict, or from a user's CSV file."""

from __future__ import annotations

import csv
import io
import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from exo_env import _core

#: Names the core understands (declared in ``exo_core::reference``), plus ``"csv"`` (a file,
#: read here).
REFERENCE_NAMES: tuple[str, ...] = (*_core.REFERENCE_NAMES, "csv")


def read_profile_csv(
    path: str | Path, time_column: str = "time", force_column: str = "force"
) -> tuple[list[float], list[float]]:
    """Reads ``time`` and ``force`` columns (header row required) from a CSV file.

    The file is UTF-8 text (a byte-order mark is skipped). Raises ``ValueError`` naming the file
    and the row for another encoding, a missing or repeated column, a non-numeric cell or fewer
    than two rows; ordering and finiteness are checked by the core.
    """
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8-sig")
    except OSError as err:
        raise ValueError(f"reference CSV {str(path)!r} cannot be read: {err.strerror}") from None
    except UnicodeDecodeError as err:
        raise ValueError(
            f"reference CSV {str(path)!r} is not UTF-8 text (byte {err.start}: "
            f"{err.object[err.start : err.start + 1]!r}); save it as UTF-8"
        ) from None
    with io.StringIO(text, newline="") as handle:
        reader = csv.DictReader(handle)
        columns = [c.strip() for c in reader.fieldnames or []]
        reader.fieldnames = columns
        for column in (time_column, force_column):
            if column not in columns:
                raise ValueError(
                    f"reference CSV {str(path)!r} has no column {column!r}; found {columns}"
                )
            if columns.count(column) > 1:
                raise ValueError(
                    f"reference CSV {str(path)!r} has the column {column!r} "
                    f"{columns.count(column)} times; name each column once"
                )
        times: list[float] = []
        forces: list[float] = []
        for row_number, row in enumerate(reader, start=2):
            try:
                t = float(row[time_column])
                f = float(row[force_column])
            except (TypeError, ValueError):
                raise ValueError(
                    f"reference CSV {str(path)!r} line {row_number}: "
                    f"{time_column}={row.get(time_column)!r}, "
                    f"{force_column}={row.get(force_column)!r} are not both numbers"
                ) from None
            if not (math.isfinite(t) and math.isfinite(f)):
                raise ValueError(
                    f"reference CSV {str(path)!r} line {row_number}: values must be finite, "
                    f"got {time_column}={t}, {force_column}={f}"
                )
            times.append(t)
            forces.append(f)
    if len(times) < 2:
        raise ValueError(f"reference CSV {str(path)!r} needs at least 2 rows, got {len(times)}")
    return times, forces


def load_reference(reference: str | Mapping[str, Any]) -> str | dict[str, Any]:
    """Turns ``{"name": "csv", "path": ...}`` into a table profile; passes others through."""
    if isinstance(reference, str):
        if reference == "csv":
            raise ValueError("reference 'csv' needs a path: {'name': 'csv', 'path': 'file.csv'}")
        return reference
    if not isinstance(reference, Mapping):
        raise ValueError(
            f"reference must be a name or a dict, got {type(reference).__name__}; "
            f"names: {', '.join(REFERENCE_NAMES)}"
        )
    spec = dict(reference)
    if spec.get("name") != "csv":
        return spec
    allowed = {"name", "path", "smoothing", "time_column", "force_column"}
    extra = set(spec) - allowed
    if extra:
        raise ValueError(
            f"unknown key(s) {sorted(extra)} for reference 'csv'; allowed: {sorted(allowed)}"
        )
    if "path" not in spec:
        raise ValueError("reference 'csv' needs a `path`")
    times, values = read_profile_csv(
        spec["path"], spec.get("time_column", "time"), spec.get("force_column", "force")
    )
    table: dict[str, Any] = {"name": "table", "times": times, "values": values}
    if "smoothing" in spec:
        table["smoothing"] = spec["smoothing"]
    return table
