"""Helpers of the bag tests: the test publisher's message makers and an independent MCAP decoder."""
import sys
from pathlib import Path

from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

sys.path.insert(0, str(Path(__file__).parent / 'nodes'))
from bag_publisher import make_frame, make_graph, make_image  # noqa: F401


def mcap_messages(path: Path):
    """(schema, channel, message, decoded) of an MCAP file, decoded by the mcap library's ROS 2 decoder."""
    with open(path, 'rb') as stream:
        yield from make_reader(stream, decoder_factories=[DecoderFactory()]).iter_decoded_messages()
