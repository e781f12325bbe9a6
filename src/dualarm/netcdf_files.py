"""The NetCDF files the project writes (runs, sweeps, the arms' records): checksummed, written
whole or not at all, and checked when read.

Every file carries the SHA-256 of its contents (:func:`content_digest`, the attribute
:data:`CHECKSUM_ATTR`); a file whose contents do not match is refused, and so is one without a
checksum unless the reader trusts it (``trust_unchecked``, ``--trust-unchecked``: a file of an
older dualarm or another program).

Writing: the dataset is serialized in memory first and only its bytes go to disk, through a
temporary file beside the target that is renamed into place (:func:`~dualarm.outputs.atomic_file`).
HDF5 writing into a full disk itself printed dozens of "Exception ignored" tracebacks and then
crashed the process (segmentation fault, measured: `dualarm run fig4 --out` under a 200 kB file
size limit); a failed plain ``write`` is an ``OSError`` like any other.
"""

from __future__ import annotations

import hashlib
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from dualarm.errors import ScenarioError
from dualarm.outputs import atomic_file

if TYPE_CHECKING:
    import xarray as xr

CHECKSUM_ATTR = "content_sha256"
TRUST_HINT = "--trust-unchecked (Python: trust_unchecked=True) reads it anyway"


def content_digest(data: xr.Dataset) -> str:
    """SHA-256 over every variable's and coordinate's values and the text attributes: a saved
    file's bytes flipped anywhere that matters change it."""
    digest = hashlib.sha256()
    for name in sorted(map(str, data.variables)):
        values = np.asarray(data[name].values)
        digest.update(f"{name}|{values.dtype.kind}|{values.shape}|".encode())
        if values.dtype.kind in "biufc":
            # an ndarray is a buffer; NumPy's stubs do not say so
            digest.update(np.ascontiguousarray(values.astype(values.dtype.newbyteorder("<"))))  # type: ignore[arg-type]
        else:
            digest.update("\x00".join(map(str, values.ravel())).encode(errors="surrogatepass"))
    for key in sorted(k for k, v in data.attrs.items() if isinstance(v, str)):
        if key != CHECKSUM_ATTR:
            digest.update(f"{key}={data.attrs[key]}".encode(errors="surrogatepass"))
    return digest.hexdigest()


def with_checksum(data: xr.Dataset) -> xr.Dataset:
    """``data`` (a shallow copy) with its :func:`content_digest` as an attribute."""
    stamped = data.copy()
    stamped.attrs[CHECKSUM_ATTR] = content_digest(data)
    return stamped


def write_netcdf(data: xr.Dataset, path: str | Path) -> Path:
    """``data`` with its checksum as NetCDF-4 at ``path``: whole, or (an ``OSError``, e.g. a
    full disk) nothing left behind."""
    path = Path(path)
    payload = with_checksum(data).to_netcdf(engine="h5netcdf")  # in memory: see the module
    with atomic_file(path) as tmp, open(tmp, "wb") as fh:
        fh.write(payload)
    return path


def check_checksum(
    data: xr.Dataset, path: Path, trust_unchecked: bool = False, field: str = "trajectory"
) -> None:
    """Refuse contents that do not match their checksum, and (unless ``trust_unchecked``) a
    file that has none; the error names ``field``."""
    stored = data.attrs.get(CHECKSUM_ATTR)
    if stored is None:
        if not trust_unchecked:
            raise ScenarioError(
                field, f"{path} carries no checksum, so it cannot be checked; {TRUST_HINT}"
            )
        return
    if stored != content_digest(data):
        raise ScenarioError(
            field,
            f"{path} is damaged: its contents do not match the checksum written with it; "
            "rerun with --out",
        )


__all__ = [
    "CHECKSUM_ATTR",
    "check_checksum",
    "content_digest",
    "with_checksum",
    "write_netcdf",
]
