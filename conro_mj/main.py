"""The pipeline as one command: assembly -> model -> settle -> IR links (-> later stages)."""

from __future__ import annotations

import argparse
import json
import sys

from conro_mj import cli
from conro_mj.assembly import AssemblyError


def run(robot_arg: str, settle_seconds: float = 2.0) -> dict:
    """Build and settle a robot; returns a summary of what was built."""
    from conro_mj.ir import IRSensor
    from conro_mj.model import build_model
    from conro_mj.sim import Sim

    assembly = cli.robot_from_arg(robot_arg)
    robot = build_model(assembly)
    sim = Sim(robot)
    took = sim.settle(settle_seconds)
    links = IRSensor(robot).links(sim.data)
    return {
        "robot": robot_arg,
        "modules": robot.docked_ids,
        "docks": len(assembly.docks),
        "mass_kg": round(float(robot.model.body_subtreemass[0]), 6),
        "root_module": robot.root,
        "settled_s": round(took, 3),
        "at_rest": sim.at_rest(),
        "ir_links": [[list(a), list(b)] for a, b in links.pairs()],
    }


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description="Assemble a Conro robot in MuJoCo and run it.")
    p.add_argument("robot", help="robot name or assembly JSON file")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    args = p.parse_args(argv)
    try:
        summary = run(args.robot)
    except (AssemblyError, cli.UsageError, ValueError) as e:
        print(f"error: {e}", file=sys.stderr)
        return cli.EXIT_BAD_INPUT
    if args.json:
        print(json.dumps(summary))
        return 0
    print(f"built {summary['robot']}: {len(summary['modules'])} modules "
          f"{summary['modules']}, {summary['docks']} docks, {summary['mass_kg']} kg, "
          f"rooted at module {summary['root_module']}")
    print(f"settled in {summary['settled_s']} s simulated (at rest: {summary['at_rest']})")
    print(f"IR links: {len(summary['ir_links'])} (host cable included)")
    return 0
