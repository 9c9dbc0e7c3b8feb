"""The processing chain: parameter schema, presets, stages and the chain that runs them.

Stages 1-6 (image stages) are :mod:`.slicing`, :mod:`.fft_filter`, :mod:`.edges`,
:mod:`.morphology`, :mod:`.vessel_mask` (and the second pass of slicing and filtering); stages
7-12 (detection) are :mod:`.markers`, :mod:`.grouping`, :mod:`.wire`, :mod:`.walls`,
:mod:`.tip_angle`, :mod:`.risk`. Every parameter is declared once in :mod:`.schema`;
:mod:`.params` holds values, presets and ``--set`` overrides; :mod:`.chain` runs the stages
with a cache and gives a :class:`FrameResult` (:mod:`.result`). No Qt, no I/O beyond presets
and template images.
"""

from utmr.pipeline.chain import Cancelled, Chain, detect_scan
from utmr.pipeline.params import Params, PresetError, apply_overrides, load_preset, parse_override, save_preset
from utmr.pipeline.result import IMAGE_NAMES, FrameResult
from utmr.pipeline.schema import SCHEMA, Param, Stage, param_by_path, search_space

__all__ = [
    "Cancelled", "Chain", "detect_scan", "Params", "PresetError", "apply_overrides", "load_preset",
    "parse_override", "save_preset", "IMAGE_NAMES", "FrameResult", "SCHEMA", "Param", "Stage",
    "param_by_path", "search_space",
]
