"""The archive of every saved agent: an ``.npz`` of arrays plus a JSON header, no pickle.

The header, a 0-d unicode array named ``header``, is a JSON object with at least
``format`` (which kind of file), ``version``, ``num_actions`` and ``num_features``. The
file kinds (Q tables, model-based agents) define the other header keys and arrays.
"""

from __future__ import annotations

import json
import zipfile
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np


def write_archive(path: str | Path, header: Mapping[str, Any], arrays: Mapping[str, Any]) -> None:
    """Write ``header`` (JSON-ready) and ``arrays`` to ``path`` as npz."""
    data = {name: np.asarray(value) for name, value in arrays.items()}
    # an open file keeps numpy from appending ".npz" to the name
    with open(path, "wb") as handle:
        np.savez(handle, header=np.array(json.dumps(dict(header))), **data)


def read_archive(
    path: str | Path,
    *,
    kind: str,
    fmt: str,
    version: int,
    required: tuple[str, ...],
    num_actions: int | None = None,
    num_features: int | None = None,
) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    """Read and check an archive written by :func:`write_archive`.

    Args:
        path: the file.
        kind: what the file holds, for messages (``"Q-table"``).
        fmt: the header's required ``format``.
        version: the header's required ``version``.
        required: arrays that must be present besides the header.
        num_actions: if given, the number of actions the file must have.
        num_features: if given, the number of state features the file must have.

    Returns:
        ``(header, arrays)``: the header's JSON object and every array but the header.

    Raises:
        FileNotFoundError: if there is no file at ``path``.
        ValueError: if the file is not such an archive, or its sizes differ from
            ``num_actions`` / ``num_features``.
    """
    where = str(path)
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"no {kind} file at {where!r}")
    try:
        with np.load(path, allow_pickle=False) as archive:
            arrays = {name: archive[name] for name in archive.files}
    except (ValueError, OSError, EOFError, zipfile.BadZipFile, AttributeError) as exc:
        raise ValueError(f"{where!r} is not a {kind} .npz file: {exc}") from None

    def bad(reason: str) -> ValueError:
        return ValueError(f"malformed {kind} file {where!r}: {reason}")

    if "header" not in arrays:
        raise bad("missing array(s) header")
    raw = arrays.pop("header")
    if raw.shape != () or raw.dtype.kind != "U":
        raise bad("the header is not a string")
    try:
        header = json.loads(str(raw))
    except json.JSONDecodeError as exc:
        raise bad(f"the header is not JSON: {exc}") from None
    if not isinstance(header, dict) or header.get("format") != fmt:
        raise bad(f"the header does not declare format {fmt!r}")
    if header.get("version") != version:
        raise bad(f"unsupported version {header.get('version')!r}")
    n_act, n_feat = header.get("num_actions"), header.get("num_features")
    if not (isinstance(n_act, int) and n_act >= 1 and isinstance(n_feat, int) and n_feat >= 0):
        raise bad("num_actions must be an int >= 1 and num_features an int >= 0")
    if not isinstance(header.get("options", {}), dict):
        raise bad("options must be a JSON object")
    missing = set(required) - set(arrays)
    if missing:
        raise bad(f"missing array(s) {', '.join(sorted(missing))}")
    if num_actions is not None and n_act != num_actions:
        raise ValueError(f"{where!r} has {n_act} actions, the environment has {num_actions}")
    if num_features is not None and n_feat != num_features:
        raise ValueError(
            f"{where!r} has {n_feat} state features, the environment has {num_features}"
        )
    return header, arrays
