"""``postproc run ...`` is parsed by an app holding ``run`` alone (``cli._alone``, which
saves building every other command at start): it answers exactly as the full app."""

from __future__ import annotations

import pytest
from typer.testing import CliRunner

from postproc import cli

from helpers import SAMPLES

POCKET = str(SAMPLES / "pocket-3axis.cls")


@pytest.mark.parametrize("args", [
    ["run", "--help"],
    ["run"],
    ["run", POCKET],
    ["run", POCKET, "--machine", "no-such-machine"],
    ["run", POCKET, "-m", "generic-3axis", "--bogus"],
    ["run", POCKET, "-m", "generic-3axis", "--lenient", "--strict"],
    ["run", POCKET, "-m", "generic-3axis", "-q"],
])
def test_the_alone_app_answers_as_the_full_one(args):
    runner = CliRunner()
    full = runner.invoke(cli.app, args, prog_name="postproc")
    alone = runner.invoke(cli._alone("run"), args, prog_name="postproc")
    assert (alone.exit_code, alone.output) == (full.exit_code, full.output)


def test_only_run_is_built_alone():
    assert [c.callback.__name__ for c in cli._alone("run").registered_commands] == ["run"]
