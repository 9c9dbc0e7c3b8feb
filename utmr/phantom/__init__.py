"""The built-in synthetic MR phantom: a guidewire with paramagnetic markers in an aortic bifurcation.

:func:`generate_phantom` builds a deterministic scan (frames as stored integers with a rescale)
and its ground truth; :func:`write_phantom` writes it as a DICOM series plus ``truth.json``.
:data:`SCENARIOS` holds the two built-in acquisitions, ``"good_contrast"`` (gradient echo,
8 mm slice) and ``"low_contrast"`` (spin echo, 20 mm slab, bright background). Besides the
markers, the scene holds static dark artefacts that are not markers (air trapped on the wall and
in a branch's ostium, a calcified wall defect, a steel clip outside the vessel, bubbles in the
filling): :mod:`utmr.phantom.artefacts`.
"""

from utmr.phantom.config import SCENARIOS, PhantomConfig, resolve_config
from utmr.phantom.dicom import write_phantom
from utmr.phantom.generate import FrameTruth, Phantom, generate_phantom

__all__ = [
    "SCENARIOS",
    "FrameTruth",
    "Phantom",
    "PhantomConfig",
    "generate_phantom",
    "resolve_config",
    "write_phantom",
]
