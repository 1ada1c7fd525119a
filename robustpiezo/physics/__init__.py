"""The three-layer PZT/PVDF/PZT cantilever with collocated sensor, written once for every number kind.

Modules: :mod:`.materials` (Table 1 records), :mod:`.stack` (layers, neutral axis,
rigidity), :mod:`.actuation` (Eqs. 1-6 and the dynamic model), :mod:`.sensing`
(Eqs. 7-11), :mod:`.circuit` (Eqs. 12-14), :mod:`.observer` (Eq. 15). Conventions
(units, signs) are stated in :mod:`.stack` and :mod:`.sensing`.
"""

from robustpiezo.physics.materials import PVDF, PZT, Material, MaterialRecord
from robustpiezo.physics.stack import Cantilever, Layer, Role, Stack, cantilever_from_parameters, three_layer

__all__ = [
    "PVDF",
    "PZT",
    "Cantilever",
    "Layer",
    "Material",
    "MaterialRecord",
    "Role",
    "Stack",
    "cantilever_from_parameters",
    "three_layer",
]
