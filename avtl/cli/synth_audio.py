"""Placeholder until its owner lands the command; replaced, not extended."""


def register(subparsers) -> None:
    pass
