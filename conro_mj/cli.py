"""The `conro-mj` command line: thin subcommands over the package's public functions.

Exit codes: 0 success, 2 bad input (bad file, unknown name, invalid assembly),
3 unknown configuration, 4 physics diverged.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from conro_mj import shapes
from conro_mj.assembly import Assembly, AssemblyError, load_assembly

EXIT_BAD_INPUT = 2
EXIT_UNKNOWN = 3
EXIT_DIVERGED = 4


class UsageError(Exception):
    """Bad input from the command line; printed as `error: ...`, exit 2."""


def robot_from_arg(name_or_file: str) -> Assembly:
    """A builder name (quadruped, snake6, ...) or a path to an assembly JSON file."""
    if name_or_file in shapes.BUILDERS:
        return shapes.BUILDERS[name_or_file]()
    path = Path(name_or_file)
    if path.suffix.lower() == ".json" or path.exists():
        return load_assembly(path)
    raise UsageError(
        f"{name_or_file!r} is neither a robot name ({', '.join(shapes.BUILDERS)}) nor a file"
    )


def cmd_assemble(args) -> int:
    from conro_mj.model import build_model

    assembly = robot_from_arg(args.robot)
    robot = build_model(assembly)
    out = robot.save(args.out)
    info = {"xml": str(out), "modules": len(robot.docked_ids), "spare": len(assembly.spare),
            "bodies": robot.model.nbody, "joints": robot.model.njnt,
            "actuators": robot.model.nu, "welds": len(robot.welds),
            "mass_kg": round(float(robot.model.body_subtreemass[0]), 6),
            "root_module": robot.root}
    if args.json:
        print(json.dumps(info))
    else:
        print(f"wrote {out}: {info['modules']} modules, {info['welds']} loop welds, "
              f"{info['mass_kg']} kg, root module {robot.root}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="conro-mj",
        description="Conro modular robots in MuJoCo: assemble, discover, identify, walk.",
    )
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")
    a = sub.add_parser("assemble", help="write the MJCF model of an assembly",
                       description="Validate an assembly and write its MJCF XML (and meshes).")
    a.add_argument("robot", help="assembly JSON file or robot name "
                   f"({', '.join(shapes.BUILDERS)})")
    a.add_argument("--out", default="robot.xml", help="output XML path (default robot.xml)")
    a.add_argument("--json", action="store_true", help="print a JSON summary")
    a.set_defaults(func=cmd_assemble)
    return p


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except (AssemblyError, UsageError, ValueError) as e:
        print(f"error: {e}", file=sys.stderr)
        return EXIT_BAD_INPUT


if __name__ == "__main__":
    sys.exit(main())
