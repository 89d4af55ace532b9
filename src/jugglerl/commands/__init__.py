"""CLI sub-commands: each module exposes ``add_parser(subparsers)`` and ``run(args) -> int``.

A command module imports no other command module; the flags they share are built by
:mod:`jugglerl.commands.options`."""
