"""Preprocessing parameters (paper IV-C); defaults are the paper's."""

from __future__ import annotations

from typing import Literal

from pydantic import Field, model_validator

from ._base import StrictModel


class QualityConfig(StrictModel):
    """Channel screening (Pollonini et al. 2014 SCI; mne-nirs PSP)."""

    sci_threshold: float = Field(0.5, ge=-1.0, le=1.0)
    short_distance_mm: float = Field(15.0, gt=0.0)  # pairs closer than this are short channels
    psp_threshold: float = Field(0.1, ge=0.0)
    psp_window_s: float = Field(10.0, gt=0.0)
    exclude_on_psp: bool = False  # the paper screens on SCI only
    max_saturated_fraction: float = Field(0.05, ge=0.0, le=1.0)


class MotionConfig(StrictModel):
    """Motion correction: wavelet (Molavi & Dumont 2012), TDDR, or none."""

    method: Literal["wavelet", "tddr", "none"] = "wavelet"
    iqr: float = Field(1.5, gt=0.0)
    wavelet: str = "db2"
    level: int = Field(4, ge=1)


class FilterConfig(StrictModel):
    """FIR band-pass (paper IV-C: 0.04-0.15 Hz)."""

    enabled: bool = True
    l_freq: float | None = Field(0.04, ge=0.0)
    h_freq: float | None = Field(0.15, gt=0.0)


class MbllConfig(StrictModel):
    """Modified Beer-Lambert law: fixed partial pathlength factor or age-dependent DPF."""

    dpf: Literal["fixed", "age"] = "fixed"
    ppf: float = Field(6.0, gt=0.0)
    age_years: float | None = Field(None, gt=0.0)

    @model_validator(mode="after")
    def _age_given_for_age_dpf(self) -> MbllConfig:
        if self.dpf == "age" and self.age_years is None:
            raise ValueError("dpf = 'age' needs age_years")
        return self


class PreprocessConfig(StrictModel):
    """Raw intensity -> OD -> SCI screening -> motion -> filter -> MBLL."""

    quality: QualityConfig = QualityConfig()
    motion: MotionConfig = MotionConfig()
    filter: FilterConfig = FilterConfig()
    mbll: MbllConfig = MbllConfig()
