"""Shared machinery for pydantic-validated TOML configuration."""

from __future__ import annotations

import hashlib
import json
import os
import tomllib
from pathlib import Path
from typing import TypeVar

from pydantic import BaseModel, ConfigDict, ValidationError

from ..errors import UserError

M = TypeVar("M", bound=BaseModel)


class StrictModel(BaseModel):
    """Base of every config model: unknown keys are errors, values are frozen."""

    model_config = ConfigDict(extra="forbid", frozen=True)


def _format_validation_error(err: ValidationError) -> str:
    parts = []
    for e in err.errors():
        loc = ".".join(str(x) for x in e["loc"]) or "<root>"
        if e["type"] == "extra_forbidden":
            parts.append(f"unknown key '{loc}'")
        else:
            parts.append(f"'{loc}': {e['msg']}")
    return "; ".join(parts)


def validate_config(model: type[M], data: dict, *, source: str | os.PathLike | None = None) -> M:
    """Validate ``data`` against ``model``, turning errors into one-line :class:`UserError`."""
    try:
        return model.model_validate(data)
    except ValidationError as err:
        raise UserError(
            f"invalid configuration: {_format_validation_error(err)}",
            path=source,
            hint="fix or remove the key (see docs/configuration.md for every key and default)",
        ) from None


def read_toml(path: str | os.PathLike, *, what: str = "config file") -> dict:
    """Parse a TOML file; a missing file or bad syntax is a one-line :class:`UserError`."""
    path = Path(path)
    if not path.is_file():
        raise UserError(f"{what} not found", path=path, hint="check the path")
    try:
        return tomllib.loads(path.read_text(encoding="utf-8"))
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as err:
        raise UserError(f"not valid TOML ({err})", path=path, hint="fix the syntax") from None


def load_toml(path: str | os.PathLike, model: type[M]) -> M:
    """Read a TOML file and validate it against ``model``."""
    return validate_config(model, read_toml(path), source=path)


def config_hash(cfg: BaseModel) -> str:
    """A stable SHA-256 (first 16 hex digits) of a config's resolved values."""
    blob = json.dumps(cfg.model_dump(mode="json"), sort_keys=True).encode()
    return hashlib.sha256(blob).hexdigest()[:16]
