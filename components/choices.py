"""Named choices shared by the architecture config and the block modules.

They live apart from `streamray_des.machine.config` because that module imports every block's
config, and blocks sit below the machine.
"""

from __future__ import annotations

from typing import Literal

#: Interconnect variants (Table 1).
Interconnect = Literal["neighbours", "full", "simple"]
#: Where address arithmetic runs (Table 7): the AGUs (StreamRay) or the filter engine (baseline).
IntegerUnits = Literal["ray_engine", "filter_engine"]
