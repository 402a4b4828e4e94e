"""`essg reproduce`: every stage of the shipped recipe and every table of the README, resumable."""
from __future__ import annotations

import argparse
import re
import sys
from pathlib import Path

from essg_common.engine import add_engine_arguments

HELP = 'every training stage of the shipped recipe, then Tables 1-3, captions and budget curves beside the README'


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the recipe, data, --only, --quick, --list and engine options to ``parser``."""
    parser.add_argument('--recipe', type=Path, default=None,
                        help='the recipe (default: the shipped one, src/essg_bringup/config/recipe.yaml)')
    parser.add_argument('--data', type=Path, default=None,
                        help='data directory (default: data/, or data/quick with --quick)')
    parser.add_argument('--only', default='', metavar='NAME[,NAME]',
                        help='run just these stages or tables (again, when done); --list names them')
    parser.add_argument('--quick', action='store_true',
                        help="the whole chain on the recipe's quick scenes with tiny budgets (minutes): "
                             'it proves the chain runs, not what the figures are')
    parser.add_argument('--readme', type=Path, default=None,
                        help="the README whose tables are compared (default: the source tree's)")
    parser.add_argument('--list', action='store_true', help='list the stages and tables, and which are done')
    add_engine_arguments(parser)


def run(args: argparse.Namespace) -> int:
    """Run the recipe (or list it); return 0, or 1 on a recipe or engine error."""
    from essg_bringup.reproduce import Recipe, ReproduceError, Reproduction, default_readme, default_recipe
    from essg_common.engine import EngineError, make_engine
    data = args.data or Path('data/quick' if args.quick else 'data')
    try:
        recipe = Recipe.load(args.recipe or default_recipe(), quick=args.quick)
        if args.list:
            return _list(recipe, Reproduction(recipe, data))
        only = [n for n in re.split(r'[,\s]+', args.only) if n]
        with make_engine(args.ray, args.ray_workers) as engine:
            Reproduction(recipe, data, engine, args.readme or default_readme()).run(only)
    except (ReproduceError, EngineError) as exc:
        print(f'essg reproduce: {exc}', file=sys.stderr)
        return 1
    print(f'tables: {data / "reproduce" / "tables"}; logs: {data / "reproduce" / "logs"}')
    return 0


def _list(recipe, reproduction) -> int:
    state = reproduction.state
    for kind, items in (('stage', recipe.stages), ('table', recipe.tables)):
        for spec in items:
            done = state.done.get(spec['name'])
            mark = (f'done in {done["seconds"]:.0f} s' if state.is_done(spec['name'], spec)
                    else 'settings changed' if done else 'to do')
            print(f'{kind:<6} {spec["name"]:<22} {mark}')
    return 0
