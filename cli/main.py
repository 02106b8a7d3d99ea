"""`picking-cli`: the command-line entry point. Each subcommand lives in its own module under cli/ (installed
as the package ``picking_cli``; run from a checkout as ``python -m cli.main``)."""

from __future__ import annotations

import argparse
import importlib
import sys

import picking  # noqa: F401  (first: it sets numpy's BLAS threads before numpy loads)

# subcommand -> (module beside this one with `add_arguments(parser)` and `main(args) -> int`, one-line help)
COMMANDS = {
    "scene": (".scene", "render an overview of the cell and the wrist camera's images"),
    "bench": (".bench", "time primitives, perception and validation on this machine"),
    "run": (".run", "run one bin session, streamed and recorded with rerun"),
    "train": (".train", "train a policy (hybrid SAC or the Berscheid baseline)"),
    "collect": (".collect", "collect a fixed dataset of heuristic transitions for offline benchmarks"),
    "eval": (".eval", "evaluate a policy over seeded episodes"),
    "policy": (".policy", "show a policy file, or write a copy that decides with other rules"),
    "view": (".view", "open a rerun recording (native or web viewer)"),
    "calibrate": (".calibrate", "hand-eye calibration of the wrist camera with a ChArUco board"),
    "reachability": (".reachability", "build the map of where the arm reaches in a scene's cell"),
}


class _Parser(argparse.ArgumentParser):
    """A wrong argument is one line naming it and what is allowed (``--help`` shows the usage)."""

    def error(self, message: str):
        self.exit(2, f"{self.prog}: {message} (see {self.prog} --help)\n")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="picking-cli", description="Learned bin picking on a Franka Panda.")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    for name, (module_name, help_text) in COMMANDS.items():
        module = importlib.import_module(module_name, __package__)
        p = sub.add_parser(name, help=help_text, description=help_text)
        module.add_arguments(p)
        p.set_defaults(_module=module)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    from picking.typed_yaml import ConfigError

    try:
        return int(args._module.main(args) or 0)
    except ConfigError as e:
        print(f"picking-cli {args.command}: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
