import subprocess
import sys

from avtl.cli import build_parser


def _walk(parser, prefix=()):
    import argparse

    yield prefix, parser
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, sub in action.choices.items():
                yield from _walk(sub, prefix + (name,))


def test_every_command_has_help(capsys):
    commands = [p for p, _ in _walk(build_parser())]
    assert ("synth",) in commands
    for prefix, parser in _walk(build_parser()):
        text = parser.format_help()
        assert "usage: avtl" in text, prefix


def test_help_runs_without_torch():
    code = (
        "import sys; from avtl.cli import main\n"
        "try:\n    main(['--help'])\nexcept SystemExit:\n    pass\n"
        "assert 'torch' not in sys.modules, 'avtl --help imported torch'\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True)
