"""``catchsim``: the client's console script.

Subcommands: ``demo``, ``dataset``, ``servers``, ``view``, ``experiment NAME``; each takes
``--out DIR``,
``--seed N`` and ``--quick``. Modules behind a subcommand are imported only when it runs.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence

from catchsim_client.experiments import EXPERIMENTS

COMMANDS: dict[str, tuple[str, str]] = {
    "demo": ("catchsim_client.demo", "launch a ball at the arm over the remote API, step by step"),
    "dataset": ("catchsim_client.dataset", "export throws: hand tracks, release states, flights"),
    "servers": ("catchsim_client.discovery", "list the servers a zenoh session finds (liveliness)"),
    "view": ("catchsim_client.view", "follow a running server in rerun (live, or to an .rrd file)"),
}


def _add_common(parser: argparse.ArgumentParser, out_default: str) -> None:
    parser.add_argument("--out", default=out_default, help="output folder (default: %(default)s)")
    parser.add_argument("--seed", type=int, default=0, help="random seed (default: %(default)s)")
    parser.add_argument("--quick", action="store_true", help="a small smoke run")


def build_parser(argv: Sequence[str] = ()) -> argparse.ArgumentParser:
    """The full parser; only the module of the command named in ``argv`` is imported.

    Importing every experiment to build ``--help`` would pull torch into every start-up and
    let one broken study break all commands, so the others get their common flags only.
    """
    words = [w for w in argv if not w.startswith("-")]
    chosen = words[:2] if words[:1] == ["experiment"] else words[:1]
    parser = argparse.ArgumentParser(prog="catchsim", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)
    for name, (module, help_text) in COMMANDS.items():
        p = sub.add_parser(name, help=help_text, description=help_text)
        _add_common(p, f"results/{name}")
        p.set_defaults(_module=module)
        if chosen == [name]:
            _module_arguments(module, p)
    exp_help = "run one study of the method (docs/method.md)"
    exp = sub.add_parser("experiment", help=exp_help, description=exp_help)
    exp_sub = exp.add_subparsers(dest="experiment", required=True)
    for name, (module, measures) in EXPERIMENTS.items():
        p = exp_sub.add_parser(name, help=measures, description=measures)
        _add_common(p, f"results/{name}")
        p.set_defaults(_module=module)
        if chosen == ["experiment", name]:
            _module_arguments(module, p)
    return parser


def _module_arguments(module: str, parser: argparse.ArgumentParser) -> None:
    add = getattr(importlib.import_module(module), "add_arguments", None)
    if add is not None:
        add(parser)


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    args = build_parser(argv).parse_args(argv)
    return int(importlib.import_module(args._module).run(args) or 0)


if __name__ == "__main__":
    sys.exit(main())
