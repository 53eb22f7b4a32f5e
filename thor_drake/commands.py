"""Subcommands of the Foundation: ``run``."""


def add_parser(subparsers) -> None:
    from thor_drake import bench

    bench.add_parser(subparsers)
