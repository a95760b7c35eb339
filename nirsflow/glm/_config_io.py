"""Read the GLM settings from a TOML file (either layout)."""

from __future__ import annotations

import os
import tomllib
from pathlib import Path

from ..config import AnalysisConfig, validate_config
from ..errors import UserError

_ANALYSIS_SECTIONS = {"preprocess", "glm", "roi", "stats"}


def load_glm_config(path: str | os.PathLike) -> AnalysisConfig:
    """An :class:`AnalysisConfig` from a TOML file.

    Two layouts are accepted: a whole analysis config (``[glm]``,
    ``[preprocess.filter]``, ...) or a file of :class:`GLMConfig` keys only
    (``method = "ols"`` at the top level), which leaves the other sections at
    their defaults. Unknown keys are errors (:class:`UserError`).
    """
    path = Path(path)
    if not path.is_file():
        raise UserError("config file not found", path=path, hint="check the path")
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as err:
        raise UserError(f"not valid TOML ({err})", path=path, hint="fix the syntax") from None
    if data and not _ANALYSIS_SECTIONS.intersection(data):
        data = {"glm": data}
    return validate_config(AnalysisConfig, data, source=path)
