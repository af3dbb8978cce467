"""Array type aliases shared across skillbank: one name per element type (numpy only).

Network weights and actions are stored as float32 (safetensors, torch); robustness, rewards
and world states are computed in float64. The two meanings used to share the name
``FloatArray``; each now has its own. Numpy alone, so :mod:`skillbank.runtime` can import it.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

#: float32 arrays: network tensors, action bounds, stored critics and actors.
Float32Array = NDArray[np.float32]
#: float64 arrays: robustness, rewards, states, GPI candidates.
Float64Array = NDArray[np.float64]
#: a world's observation as it comes, float32 or float64 (read as float64, exactly).
ObservationArray = NDArray[np.float32] | NDArray[np.float64]
