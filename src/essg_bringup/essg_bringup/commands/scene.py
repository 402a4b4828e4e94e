"""`essg scene`: list the simulator's scenes, describe one, picture one, count a split."""
from __future__ import annotations

import argparse
import collections
import json
import sys
from pathlib import Path

from essg_common.engine import add_engine_arguments, make_engine

HELP = 'list, describe, picture and generate the embedded simulator\'s scenes (list, info, show, stats, generate)'


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the actions list, info, show, stats and generate and their options to ``parser``."""
    sub = parser.add_subparsers(dest='scene_command', metavar='ACTION')
    ls = sub.add_parser('list', help='scene names, optionally of one split')
    ls.add_argument('--split', choices=['train', 'val', 'test', 'robothor', 'ithor'], default=None)
    ls.add_argument('--room-type', default=None, help='kitchen, living_room, bedroom, bathroom or robothor')
    ls.add_argument('--houses', action='store_true', help='the generated houses (of --split) instead')
    info = sub.add_parser('info', help='objects, relations and viewpoints of one scene')
    info.add_argument('name')
    info.add_argument('--json', action='store_true', help='print JSON')
    info.add_argument('--relations', action='store_true', help='also list every ground-truth relation')
    show = sub.add_parser('show', help='write frame.png, instances.png, depth.png and topdown.png of a viewpoint')
    show.add_argument('name')
    where = show.add_mutually_exclusive_group()
    where.add_argument('--viewpoint', default=None, help='ix,iy,heading, or "auto": the one that sees most objects')
    where.add_argument('--seed', type=int, default=None, help='a random reachable viewpoint of this seed')
    show.add_argument('--out', required=True, help='output directory')
    show.add_argument('--width', type=int, default=300)
    show.add_argument('--height', type=int, default=300)
    show.add_argument('--fov', type=float, default=90.0, help='vertical field of view (deg)')
    show.add_argument('--pitch', type=float, default=0.0, help='camera pitch (deg, down positive)')
    stats = sub.add_parser('stats', help='objects, ground-truth relations and reachable viewpoints per split')
    stats.add_argument('--split', action='append', default=None,
                       help='split(s) to count (default: train, val, test, robothor)')
    stats.add_argument('--houses', action='store_true', help='count the generated houses of each split instead')
    stats.add_argument('--json', action='store_true')
    gen = sub.add_parser('generate', help='generate multi-room houses (ProcTHOR-style) into the houses dir, resumable')
    gen.add_argument('--houses', type=int, required=True, metavar='N', help='how many houses')
    gen.add_argument('--split', choices=['train', 'val', 'test'], required=True,
                     help="the split (procthor's asset split too: test houses use test assets)")
    gen.add_argument('--start', type=int, default=0, metavar='K',
                     help='first house index: House_<split>_<K> .. (the name fixes the seed, docs/houses.md)')
    gen.add_argument('--seed', type=int, default=0, metavar='S',
                     help='seed family: 0 (default) gives House_<split>_<K>, S > 0 others: House_<split>_<K>_s<S>')
    gen.add_argument('--overwrite', action='store_true', help='generate again the houses that are there')
    gen.add_argument('--json', action='store_true', help='print one JSON summary per house')
    add_engine_arguments(gen)


def run(args: argparse.Namespace) -> int:
    """Run the chosen scene action; return its exit status (1 on a bad scene or viewpoint, 2 without an action)."""
    from essg_sim_bridge.navigation import NavigationError
    from essg_sim_bridge.scenes import SceneError
    handlers = {'list': _list, 'info': _info, 'show': _show, 'stats': _stats, 'generate': _generate}
    if args.scene_command not in handlers:
        print('essg scene: choose one of list, info, show, stats, generate (see essg scene --help)', file=sys.stderr)
        return 2
    try:
        return handlers[args.scene_command](args)
    except (SceneError, NavigationError, ValueError) as exc:
        print(f'essg scene: {exc}', file=sys.stderr)
        return 1


def _list(args) -> int:
    from essg_sim_bridge.houses import generated_house_names
    from essg_sim_bridge.scenes import scene_names, scene_split
    if args.houses:
        if args.split not in (None, 'train', 'val', 'test'):
            raise ValueError(f'houses are split train, val or test, not {args.split}')
        names = generated_house_names(args.split)
    else:
        names = scene_names(args.split, args.room_type)
    for name in names:
        print(f'{name}\t{scene_split(name)}')
    return 0


def scene_summary(name: str) -> dict:
    """Counts of one scene: objects (by label), relations (by predicate), reachable cells and viewpoints."""
    from essg_sim_bridge.ground_truth import ground_truth_graph
    from essg_sim_bridge.navigation import NavGrid
    from essg_sim_bridge.scenes import load_scene
    scene = load_scene(name)
    graph = ground_truth_graph(scene)
    grid = NavGrid(scene)
    return {
        'name': scene.name, 'room_type': scene.room_type, 'split': scene.split,
        'extent': [round(v, 3) for v in scene.extent], 'wall_height': scene.wall_height,
        'objects': len(scene.objects), 'relations': len(graph.edges),
        'reachable_cells': len(grid.cells), 'viewpoints': len(grid.viewpoints()),
        'labels': dict(collections.Counter(o.label for o in scene.objects).most_common()),
        'predicates': dict(collections.Counter(r.predicate for r in graph.relations()).most_common()),
        '_graph': graph,
    }


def _info(args) -> int:
    info = scene_summary(args.name)
    graph = info.pop('_graph')
    if args.relations:
        info['relation_list'] = [f'{graph.nodes[r.subject].label}#{r.subject} {r.predicate} '
                                 f'{graph.nodes[r.object].label}#{r.object}' for r in graph.relations()]
    if args.json:
        print(json.dumps(info, indent=1))
        return 0
    print(f'{info["name"]}: {info["room_type"]}, split {info["split"]}, floor extent {info["extent"]} m, '
          f'walls {info["wall_height"]} m')
    print(f'  {info["objects"]} objects: ' + ', '.join(f'{k} x{v}' for k, v in info['labels'].items()))
    print(f'  {info["relations"]} ground-truth relations: ' +
          ', '.join(f'{k} {v}' for k, v in info['predicates'].items()))
    print(f'  {info["reachable_cells"]} reachable cells, {info["viewpoints"]} viewpoints (x 4 headings)')
    for line in info.get('relation_list', []):
        print('   ', line)
    return 0


def _parse_viewpoint(text: str):
    from essg_sim_bridge.navigation import Viewpoint
    try:
        ix, iy, h = (int(v) for v in text.split(','))
    except ValueError:
        raise ValueError(f'--viewpoint {text!r} is not ix,iy,heading (three integers)') from None
    return Viewpoint(ix, iy, h)


def _best_viewpoint(sim, limit: int = 240):
    """The viewpoint (of an even sample of at most ``limit``) whose frame shows the most objects."""
    import numpy as np
    vps = sim.viewpoints()
    sample = vps[::max(1, len(vps) // limit)]
    scores = [(len([i for i, c in enumerate(np.bincount(sim.render(v).instances.ravel())) if i and c >= 30]), -k, v)
              for k, v in enumerate(sample)]
    return max(scores)[2]


def _show(args) -> int:
    import numpy as np

    from essg_sim_bridge.backend import SimConfig
    from essg_sim_bridge.ground_truth import visible_objects
    from essg_sim_bridge.pictures import depth_picture, instance_picture, save_png, topdown_figure
    from essg_sim_bridge.simulator import EmbeddedSimulator
    sim = EmbeddedSimulator(SimConfig(width=args.width, height=args.height, fov_deg=args.fov,
                                      camera_pitch_deg=args.pitch))
    sim.load(args.name)
    if args.viewpoint == 'auto':
        vp = _best_viewpoint(sim)
    elif args.viewpoint:
        vp = _parse_viewpoint(args.viewpoint)
    else:
        vp = sim.random_viewpoint(args.seed or 0)
    obs = sim.reset(args.name, start=vp)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    save_png(obs.rgb, out / 'frame.png')
    save_png(instance_picture(obs.instances), out / 'instances.png')
    save_png(depth_picture(obs.depth), out / 'depth.png')
    fig = topdown_figure(sim.scene, grid=sim.nav_grid, viewpoint=vp, fov_deg=_horizontal_fov(obs))
    fig.savefig(out / 'topdown.png')
    seen = visible_objects(obs)
    labels = {o.object_id: o.label for o in sim.scene.objects}
    x, y, yaw = sim.viewpoint_pose(vp)
    print(f'{args.name} viewpoint {tuple(vp)} (x {x:.2f} m, y {y:.2f} m, yaw {np.degrees(yaw):.0f} deg): '
          f'{len(seen)} objects visible; depth {np.nanmin(obs.depth):.2f}-{np.nanmax(obs.depth):.2f} m')
    for oid, pixels in sorted(seen.items(), key=lambda kv: -kv[1]):
        print(f'  {labels[oid]:<16} {pixels:>6} px  {oid}')
    print(f'wrote {out}/frame.png, instances.png, depth.png, topdown.png')
    return 0


def _horizontal_fov(obs) -> float:
    import math
    return math.degrees(2 * math.atan((obs.rgb.shape[1] / 2) / obs.K[0, 0]))


def _stats(args) -> int:
    if args.houses:
        return _house_stats(args)
    from tqdm import tqdm

    from essg_sim_bridge.scenes import scene_names
    splits = args.split or ['train', 'val', 'test', 'robothor']
    rows = []
    for split in splits:
        names = scene_names(split)
        totals = collections.Counter()
        for name in tqdm(names, desc=split, leave=False, file=sys.stderr):
            info = scene_summary(name)
            totals.update(objects=info['objects'], relations=info['relations'], viewpoints=info['viewpoints'],
                          cells=info['reachable_cells'])
        rows.append({'split': split, 'scenes': len(names), **dict(totals)})
    if args.json:
        print(json.dumps(rows, indent=1))
        return 0
    print(f'{"split":<9} {"scenes":>6} {"objects":>8} {"/scene":>7} {"relations":>10} {"/scene":>7} '
          f'{"viewpoints":>11} {"/scene":>7}')
    for r in rows:
        n = max(r['scenes'], 1)
        print(f'{r["split"]:<9} {r["scenes"]:>6} {r["objects"]:>8} {r["objects"] / n:>7.1f} {r["relations"]:>10} '
              f'{r["relations"] / n:>7.1f} {r["viewpoints"]:>11} {r["viewpoints"] / n:>7.1f}')
    return 0


HOUSE_COUNTS = ('rooms', 'doors', 'windows', 'objects', 'small_objects', 'relations', 'viewpoints')


def _house_table(rows: list[dict], key: str) -> None:
    print(f'{key:<14} {"houses":>6} ' + ' '.join(f'{c:>13}' for c in HOUSE_COUNTS))
    for r in rows:
        n = max(r['houses'], 1)
        print(f'{r[key]:<14} {r["houses"]:>6} ' + ' '.join(f'{r[c]:>6} ({r[c] / n:>4.1f})' for c in HOUSE_COUNTS))


def _generate(args) -> int:
    import statistics

    from essg_sim_bridge.houses import generate_task, house_names, houses_dir
    names = house_names(args.split, args.houses, args.start, args.seed)
    print(f'essg scene generate: {len(names)} houses in {houses_dir()}', file=sys.stderr)
    with make_engine(args.ray, args.ray_workers) as engine:
        rows = list(engine.map(generate_task, [(n, args.overwrite) for n in names], desc='houses', unit='house'))
    if args.json:
        for row in rows:
            print(json.dumps(row))
        return 0
    fresh = [r['seconds'] for r in rows if r['generated']]
    totals = {'split': args.split, 'houses': len(rows), **{c: sum(r[c] for r in rows) for c in HOUSE_COUNTS}}
    _house_table([totals], 'split')
    if fresh:
        print(f'generated {len(fresh)} (the others were there): {statistics.median(fresh):.1f} s median per house, '
              f'mean {statistics.mean(fresh):.1f}, max {max(fresh):.1f}; redraws '
              f'{sum(r["attempts"] - 1 for r in rows if r["generated"])}, asset-group overlaps rejected '
              f'{sum(r["group_collisions"] for r in rows if r["generated"])} of '
              f'{sum(r["group_tests"] for r in rows if r["generated"])}')
    return 0


def _house_stats(args) -> int:
    from tqdm import tqdm

    from essg_sim_bridge.houses import generated_house_names, house_path, house_scene, house_summary
    rows = []
    for split in args.split or ['train', 'val', 'test']:
        names = generated_house_names(split)
        totals = collections.Counter()
        for name in tqdm(names, desc=split, leave=False, file=sys.stderr):
            house = json.loads(house_path(name).read_text())
            info = house_summary(house_scene(name, house), house)
            totals.update({c: info[c] for c in HOUSE_COUNTS})
        rows.append({'split': split, 'houses': len(names), **{c: totals[c] for c in HOUSE_COUNTS}})
    if args.json:
        print(json.dumps(rows, indent=1))
    else:
        _house_table(rows, 'split')
    return 0
