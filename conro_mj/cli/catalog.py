"""enumerate, catalog: the configurations there can be, and the ones the catalog knows."""

from __future__ import annotations

import json

import numpy as np

from conro_mj.cli import UsageError, _decided
from conro_mj.cli.arguments import CATALOG_HELP, _force_arg


def register(subparsers) -> None:
    e = subparsers.add_parser(
        "enumerate", help="count non-isomorphic Conro trees",
        description="Every non-isomorphic tree of 1..N modules, by docking and canonical "
        "keys; also how many build with straight joints.")
    e.add_argument("--max-modules", type=int, required=True, metavar="N",
                   help="list the configurations of 1 to N modules")
    e.add_argument("--orientations", action="store_true",
                   help="count belly-up and belly-down docks as different")
    e.add_argument("--no-buildable", action="store_true", help="skip the geometry check")
    _force_arg(e)
    e.add_argument("--json", action="store_true", help="print one JSON object")
    e.set_defaults(func=cmd_enumerate)

    c = subparsers.add_parser(
        "catalog", help="list or show catalog entries",
        description="The known configurations in catalog/ and their gaits.")
    c.add_argument("action", choices=["list", "show"])
    c.add_argument("name", nargs="?", help="entry to show")
    c.add_argument("--catalog", default=None, help=CATALOG_HELP)
    c.add_argument("--json", action="store_true", help="print JSON")
    c.set_defaults(func=cmd_catalog)


def cmd_enumerate(args) -> int:
    from conro_mj.topology import enumerate as en

    if args.max_modules < 1:
        raise UsageError(f"--max-modules must be at least 1, got {args.max_modules}")
    en.check_size(args.max_modules, "--max-modules", args.orientations, args.force)
    data = en.count_configurations(args.max_modules, args.orientations,
                                   progress=not args.json,
                                   buildable=not args.no_buildable)
    _decided()
    if args.json:
        print(json.dumps(data))
        return 0
    view = "belly-up/down told apart" if args.orientations else "orientations ignored"
    print(f"non-isomorphic Conro trees ({view}):")
    print(f"{'modules':>8} {'configurations':>15} {'straight-buildable':>19}")
    for n, c in data["counts"].items():
        b = "-" if data["straight_buildable"] is None else data["straight_buildable"][n]
        print(f"{n:>8} {c:>15} {b:>19}")
    return 0


def cmd_catalog(args) -> int:
    from conro_mj.control import catalog as cat

    catalog = cat.load_catalog(args.catalog)
    if args.action == "list":
        if args.name:
            raise UsageError(f"catalog list takes no NAME, got {args.name!r}")
        rows = [{"name": e.name, "modules": len(e.configuration.modules),
                 "file": e.data.path.name, "description": e.data.description}
                for e in sorted(catalog, key=lambda e: e.name)]
        if args.json:
            print(json.dumps(rows))
        else:
            for r in rows:
                print(f"{r['name']:<12} {r['modules']:>2} modules  {r['description']}")
        return 0
    if not args.name:
        raise UsageError("catalog show needs a NAME (see: conro-mj catalog list)")
    spec = cat.find(catalog, args.name)
    data = json.loads(spec.path.read_text())
    if args.json:
        print(json.dumps(data))
    else:
        print(f"{spec.name}: {spec.description}")
        print(f"file: {spec.path}")
        print(f"gait: period {spec.gait.period:.3f} s, heading {spec.gait.heading_deg:g} deg "
              f"of role {spec.gait.heading_role}")
        for m, role in spec.roles.items():
            waves = spec.gait.roles.get(role, {})
            shown = "  ".join(
                f"{j} {np.degrees(w.offset):+.1f}{np.degrees(w.amplitude):+.1f}sin(.+{w.phase:.2f})"
                for j, w in waves.items())
            print(f"  module {m:>3} {role:<20} {shown}")
    return 0
