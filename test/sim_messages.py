"""Messages of simulator observations for tests that play the role of a node (essg_bringup.testing)."""
from essg_bringup.testing import frame_msg

__all__ = ['frame_msg']
