"""The ``pivot`` command as a whole: every subcommand is registered and documented."""

from __future__ import annotations

from typer.testing import CliRunner

from pivot_nav.cli.main import build_app

COMMANDS = ("demo", "costmap", "plan", "assess", "ground", "teach", "sim", "bench", "vlm-noise")


def test_every_subcommand_is_registered_with_help() -> None:
    runner = CliRunner()
    app = build_app()
    assert build_app() is app  # registering twice is a no-op
    result = runner.invoke(app, ["--help"])
    assert result.exit_code == 0
    for name in COMMANDS:
        assert name in result.output
        sub = runner.invoke(app, [name, "--help"])
        assert sub.exit_code == 0, (name, sub.output)
        if name != "bench":
            assert "--config" in sub.output and "--set" in sub.output


def test_unknown_override_is_a_bad_input_exit() -> None:
    result = CliRunner().invoke(
        build_app(), ["plan", "x.npz", "--path", "p.csv", "--start", "0,0,0", "--set", "nosuch.field=1"]
    )
    assert result.exit_code == 2
    assert "unknown section 'nosuch'" in result.output
