"""`essg bag info|check|recover BAG`: look into, verify and salvage the recorder's bags (no ROS needed)."""
from __future__ import annotations

import argparse
import json
import sys
from collections import Counter

HELP = ("inspect a recorded bag (info), decode every message (check), salvage a killed recorder's bag (recover), "
        "or publish it again with its timing (play)")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the actions info, check, recover and play and their options to ``parser``."""
    sub = parser.add_subparsers(dest='bag_command', metavar='ACTION', required=True)
    info = sub.add_parser('info', help='topics, types, counts, duration, the recorder\'s counts (an unfinished '
                          'bag: what reached the disk)')
    info.add_argument('bag')
    info.add_argument('--json', action='store_true', help='machine-readable output')
    check = sub.add_parser('check', help='decode every message; exit 1 if any fails, counts disagree or the bag '
                           'is unfinished')
    check.add_argument('bag')
    recover = sub.add_parser('recover', help='copy the complete part of an unfinished bag into a new one')
    recover.add_argument('bag', help='bag directory (or .mcap file) of a recorder that was killed')
    recover.add_argument('output', help='path of the new bag (must not exist)')
    play = sub.add_parser('play', help='publish the messages again, with their recorded timing and QoS')
    play.add_argument('bag')
    play.add_argument('--topics', nargs='+', metavar='TOPIC', help='only these topics (default: all)')
    play.add_argument('--rate', type=float, default=1.0, help='speed factor (default 1.0)')
    play.add_argument('--clock', action='store_true', help='publish /clock with the bag time (use_sim_time nodes)')
    play.add_argument('--remap', nargs='+', default=[], metavar='FROM:=TO', help='publish a topic under another name')
    play.add_argument('--wait-for-subscribers', type=float, default=0.0, metavar='S',
                      help='first wait up to S seconds until every played topic has a subscriber')


def run(args: argparse.Namespace) -> int:
    """Run the chosen bag action; return its exit status (1 on a BagError)."""
    from essg_bringup.bags import BagError

    try:
        return {'info': _info, 'check': _check, 'recover': _recover, 'play': _play}[args.bag_command](args)
    except BagError as exc:
        print(f'essg bag {args.bag_command}: {exc}', file=sys.stderr)
        return 1


def _info(args: argparse.Namespace) -> int:
    from essg_bringup.bags import summarize

    summary = summarize(args.bag)
    if args.json:
        print(json.dumps({'path': str(summary.path), 'complete': summary.complete,
                          'message_count': summary.message_count,
                          'duration_s': summary.duration_s, 'size_bytes': summary.size_bytes,
                          'topics': {t.name: {'type': t.msgtype, 'count': t.count, 'qos': t.qos}
                                     for t in summary.topics.values()},
                          'recording_stats': summary.stats}, indent=2, default=str))
    else:
        print(summary.format())
    return 0


def _check(args: argparse.Namespace) -> int:
    from essg_bringup.bags import read_messages, summarize

    summary = summarize(args.bag)
    decoded = Counter(m.topic for m in read_messages(args.bag))
    problems = [f'{t.name}: index says {t.count}, decoded {decoded[t.name]}'
                for t in summary.topics.values() if decoded[t.name] != t.count]
    if not summary.complete:
        problems.append(f'the bag is unfinished (its recorder did not close it); its {summary.message_count} '
                        f'messages up to the last complete chunk decode; `essg bag recover` makes a finished copy')
    stats = summary.stats or {}
    for topic, counts in stats.get('topics', {}).items():
        if counts.get('written') != decoded[topic]:
            problems.append(f'{topic}: recorder wrote {counts.get("written")}, bag has {decoded[topic]}')
        if counts.get('received') != counts.get('written'):
            problems.append(f'{topic}: recorder received {counts.get("received")}, wrote {counts.get("written")}')
    for line in problems:
        print(f'PROBLEM {line}')
    print(f'{sum(decoded.values())} messages on {len(decoded)} topics decoded'
          + ('' if problems else '; counts agree'))
    return 1 if problems else 0


def _recover(args: argparse.Namespace) -> int:
    from essg_bringup.bags import recover_bag

    counts = recover_bag(args.bag, args.output)
    print(f'recovered {sum(counts.values())} messages into {args.output}: '
          + ', '.join(f'{t} {n}' for t, n in sorted(counts.items())))
    return 0


def _play(args: argparse.Namespace) -> int:
    import rclpy

    from essg_bringup.bag_player import PlayError, PlayOptions, parse_remaps, play

    try:
        options = PlayOptions(topics=args.topics, rate=args.rate, clock=args.clock, remap=parse_remaps(args.remap),
                              wait_for_subscribers=args.wait_for_subscribers)
    except PlayError as exc:
        print(f'essg bag play: {exc}', file=sys.stderr)
        return 1
    rclpy.init()
    node = rclpy.create_node('essg_bag_player')
    try:
        counts = play(args.bag, node, options)
    except PlayError as exc:
        print(f'essg bag play: {exc}', file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        return 130
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    print(f'played {sum(counts.values())} messages: ' + ', '.join(f'{t} {n}' for t, n in sorted(counts.items())))
    return 0
