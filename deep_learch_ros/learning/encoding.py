"""Network inputs from occupancy grids."""

import numpy as np

from ..worlds.occupancy import HEADING, OCCUPIED, UNKNOWN

#: Input channels: occupied, unknown, the moving object's heading pixels.
CHANNELS = ('occupied', 'unknown', 'heading')


def encode_occupancy(occupancy: np.ndarray) -> np.ndarray:
    """Return float32 [N, 3, H, W] indicator channels for occupancy int8 [N, H, W]."""
    occupancy = np.asarray(occupancy)
    return np.stack([occupancy == OCCUPIED, occupancy == UNKNOWN, occupancy == HEADING],
                    axis=1).astype(np.float32)
