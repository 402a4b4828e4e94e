"""Test node run by essg_common's run_node that will not stop: ``spin`` (its callback swallows the SIGINT and
blocks) or ``exit`` (its on_exit blocks)."""
import sys
import time

from rclpy.node import Node

from essg_common.node_runner import run_node


class StuckNode(Node):
    def __init__(self, where: str):
        super().__init__('stuck_node')
        self.where = where
        self.create_timer(0.05, self.tick)
        print('READY', flush=True)

    def tick(self) -> None:
        if self.where != 'spin':
            return
        while True:   # a callback that never returns, whatever arrives
            try:
                time.sleep(60)
            except KeyboardInterrupt:
                print('swallowed SIGINT', flush=True)


def hang(node: StuckNode) -> None:
    if node.where == 'exit':
        time.sleep(600)


if __name__ == '__main__':
    sys.exit(run_node(lambda: StuckNode(sys.argv[1]), 'stuck_node', on_exit=hang, args=sys.argv[:1]))
