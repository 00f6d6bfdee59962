"""``energy-planner demo [--cell NAME] [--out DIR] [--results FILE.md]``:
``energy_planner.nodes.demo.run(args)`` with ``args.cell`` (a shipped cell's name or a
cell file, default pick_and_place), ``args.out`` (a ``Path``, default ``out/``)
``args.results`` (a ``Path`` or None: the page ``demo_page`` writes) and ``args.section``
(write the run as its cell's section of that page, keeping the other cells'); the exit
status is the demo's."""
from __future__ import annotations

from pathlib import Path

from energy_planner.cli.common import EXIT_SUCCESS


def add_parser(commands, parents) -> None:
    parser = commands.add_parser('demo', parents=parents, help='run the demo',
                                 description='Run the demo (energy_planner.nodes.demo).')
    parser.add_argument('--cell', default='pick_and_place', metavar='NAME',
                        help='shipped cell (config/cells/NAME.yaml) or a cell file '
                             '(default pick_and_place)')
    parser.add_argument('--out', type=Path, default=Path('out'), metavar='DIR',
                        help='output directory (default out/)')
    parser.add_argument('--results', type=Path, default=None, metavar='FILE.md',
                        help='also write the Table 4.1 analog, with the date, commit and '
                             'machine, to this page (make demo: docs/DEMO.md)')
    parser.add_argument('--section', action='store_true',
                        help="with --results: write the run as its cell's section of the "
                             "page, keeping the other cells' sections (make demo "
                             'CELL=line4: docs/DEMO_LINES.md)')
    parser.set_defaults(run=run)


def run(args) -> int:
    # Imported here: the demo needs ROS, the other subcommands do not.
    from energy_planner.nodes.demo import run as run_demo
    code = run_demo(args)
    return EXIT_SUCCESS if code is None else int(code)
