"""``clickswarm deploy``: a mined policy.json as JSON, Python or C code (paper, section 3.3)."""

from __future__ import annotations

import argparse
from pathlib import Path

from swarm import commandline


def add_commands(subparsers: argparse._SubParsersAction) -> None:
    p = commandline.add_command(
        subparsers, "deploy", """
            export a mined policy as dependency-free code

            Write the mined decision tree as nested if/else code (Python or C) or as a minimal
            JSON policy, and print its footprint.""",
        examples=["clickswarm deploy mined/policy.json --lang c --out policy.c",
                  "clickswarm deploy mined/policy.json --out deployed.json"],
        func=run_deploy)
    p.add_argument("policy", type=Path, metavar="POLICY.json",
                   help="policy.json written by `clickswarm mine`")
    p.add_argument("--lang", choices=("json", "python", "c"), default="json",
                   help="what to write: a minimal JSON policy (play --policy mined:FILE takes "
                   "it), or the tree as Python or C code")
    p.add_argument("--out", type=Path, required=True, metavar="FILE", help="file to write")


def run_deploy(args: argparse.Namespace) -> int:
    from deploy.export import export
    from swarm.mined_tree import MinedTree

    tree = MinedTree.load(args.policy)
    result = export(tree, args.lang, origin=args.policy.name)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(result.code, encoding="utf-8")
    print(f"{args.out}: {result.footprint()}")
    return 0
