"""The ``pivot`` command as a whole: every command registered, documented with working examples,
its choices checked by the parser, its shared options meaning one thing."""

from __future__ import annotations

import shlex
from collections.abc import Iterator
from typing import Any

import pytest
import typer
from typer.testing import CliRunner

from pivot_nav.cli.main import build_app
from pivot_nav.cli.options import Scene

# Wide enough that no help line or error box wraps a value.
_WIDE = {"COLUMNS": "400", "TERMINAL_WIDTH": "400"}


# typer ships its own click; its command objects are reached through typer.main.get_command.
Command = Any


def _is_group(cmd: Command) -> bool:
    return hasattr(cmd, "list_commands")


def _sub(group: Command, name: str) -> Command:
    sub = group.get_command(typer.Context(group), name)
    assert sub is not None, name
    return sub


def _walk(group: Command, prefix: tuple[str, ...] = ()) -> Iterator[tuple[tuple[str, ...], Command]]:
    for name in group.list_commands(typer.Context(group)):
        cmd = _sub(group, name)
        path = (*prefix, name)
        yield path, cmd
        if _is_group(cmd):
            yield from _walk(cmd, path)


def _root() -> Command:
    group = typer.main.get_command(build_app())
    assert _is_group(group)
    return group


ALL = [(), *(path for path, _ in _walk(_root()))]


def test_every_command_is_registered_and_bench_is_not_one() -> None:
    app = build_app()
    assert build_app() is app  # registering twice is a no-op
    names = {p[0] for p in ALL if p}
    expected = {"assess", "calibrate", "compare", "costmap", "demo", "ground", "plan", "report", "ros"}
    assert expected | {"sim", "study", "teach", "vlm-noise"} == names
    assert {p[1] for p in ALL if len(p) == 2} == {"run", "sim", "teach"}
    # Benchmarks are a developer tool (make bench), not part of the runtime CLI.
    res = CliRunner().invoke(app, ["bench"])
    assert res.exit_code == 2 and "No such command 'bench'" in res.output


def _params(paths: list[tuple[str, ...]]) -> list[object]:
    return [pytest.param(p, id=" ".join(p) or "pivot") for p in paths]


@pytest.mark.parametrize("path", _params(ALL))
def test_help_ends_with_examples(path: tuple[str, ...]) -> None:
    res = CliRunner().invoke(build_app(), [*path, "--help"], env=_WIDE)
    assert res.exit_code == 0, res.output
    text = res.output
    assert "Examples:" in text, text
    # The block comes last: after every panel of options and commands (typer's epilog), each
    # line a pivot command.
    tail = text[text.rindex("Examples:") :]
    assert text.rindex("╰") < text.rindex("Examples:")
    lines = [ln.strip(" │") for ln in tail.splitlines()[1:] if ln.strip(" │")]
    assert 2 <= len(lines) <= 4 and all(ln.startswith("pivot ") for ln in lines), lines


def _examples_of(cmd: Command) -> list[str]:
    epilog = cmd.epilog or ""
    if "Examples:" not in epilog:
        return []
    body = epilog.split("Examples:", 1)[1]
    return [ln.strip().replace("\\[", "[") for ln in body.splitlines() if ln.strip()]


def _parse(root: Command, argv: list[str]) -> tuple[tuple[str, ...], Any]:
    """Parse ``argv`` down to the command it names, as the shell would hand it to pivot
    (required options, types and choices checked; the command itself is not run)."""
    ctx = root.make_context("pivot", list(argv))
    cmd = root
    path: list[str] = []
    while _is_group(cmd):
        args = [*getattr(ctx, "_protected_args", []), *ctx.args]
        if not args:
            break
        name, sub, rest = cmd.resolve_command(ctx, args)
        assert sub is not None and name is not None
        path.append(name)
        if "--help" in rest:
            return tuple(path), None
        ctx = sub.make_context(name, list(rest), parent=ctx)
        cmd = sub
    return tuple(path), ctx


@pytest.mark.parametrize("path", _params(ALL))
def test_every_example_parses_against_its_command(path: tuple[str, ...]) -> None:
    root = _root()
    cmd = root
    for name in path:
        cmd = _sub(cmd, name)
    lines = _examples_of(cmd)
    assert lines, f"{' '.join(path) or 'pivot'} has no examples"
    for line in lines:
        argv = shlex.split(line, comments=True)
        assert argv[0] == "pivot", line
        parsed, ctx = _parse(root, argv[1:])
        # A command's examples are of that command (a group's: of its subcommands).
        assert parsed[: len(path)] == path, (line, parsed)
        if ctx is not None:
            assert ctx.command.name == parsed[-1]


@pytest.mark.parametrize(
    ("argv", "allowed"),
    [
        (["calibrate", "drive/", "--assessor", "walk"], ["openai", "replay", "sim"]),
        (["assess", "scan.bin", "--roi", "4,-1;7,-1;7,1", "--assessor", "walk"], ["openai", "replay", "sim"]),
        (["assess", "scan.bin", "--roi", "4,-1;7,-1;7,1", "--api", "soap"], ["responses", "chat"]),
        (["ground", "drive/", "--time-source", "wall"], ["header", "bag"]),
        (["calibrate", "drive/", "--time-source", "wall"], ["header", "bag"]),
        (["teach", "--segment", "lake"], ["all", "building", "grass", "woods", "parking-lot"]),
        (["vlm-noise", "--segment", "moon"], ["all", "building", "grass", "woods", "parking-lot"]),
        (["ros", "sim", "--scene", "moon"], [s.value for s in Scene]),
        (["ros", "run", "--assessor", "walk"], ["openai", "replay", "sim"]),
        (["ros", "run", "--scene", "moon"], ["hedge-manikin", "tall-grass", "rock-in-grass"]),
    ],
)
def test_a_bad_choice_is_rejected_by_the_parser_with_the_allowed_values(
    argv: list[str], allowed: list[str]
) -> None:
    res = CliRunner().invoke(build_app(), argv, env=_WIDE)
    assert res.exit_code == 2, res.output
    text = " ".join(res.output.split())
    assert f"'{argv[-1]}' is not one of" in text, text
    for value in allowed:
        assert f"'{value}'" in text, (value, text)


def test_scene_choices_are_the_scenes_make_scene_builds() -> None:
    from pivot_nav.sim.kinds import SegmentChoice
    from pivot_nav.sim.scenario import SCENES, TEST_KINDS

    assert {s.value for s in Scene} == {*(c.value for c in SegmentChoice), *SCENES, *TEST_KINDS}


@pytest.mark.parametrize(
    "argv",
    [
        ["ground", "drive/", "--workers", "0"],
        ["calibrate", "drive/", "--workers", "0"],
    ],
)
def test_workers_below_one_is_rejected(argv: list[str]) -> None:
    res = CliRunner().invoke(build_app(), argv, env=_WIDE)
    assert res.exit_code == 2
    text = " ".join(res.output.split())
    assert "Invalid value for '--workers'" in text and "greater than or equal to 1" in text, text


def test_out_workers_and_seed_have_one_meaning_wherever_they_appear() -> None:
    """One help, one default (so one option definition) in every command that takes each."""
    flags = ("--out", "--workers", "--scheduler", "--seed")
    seen: dict[str, dict[str, tuple[str, object]]] = {f: {} for f in flags}
    for path, cmd in _walk(_root()):
        for param in cmd.params:
            for flag in flags:
                if param.param_type_name == "option" and flag in param.opts:
                    seen[flag][" ".join(path)] = (param.help or "", param.default)
    assert {"ground", "calibrate"} <= set(seen["--workers"]) & set(seen["--scheduler"])
    assert {"teach", "ros run", "ros sim"} <= set(seen["--seed"])
    assert {"assess", "calibrate", "compare", "costmap", "ground", "plan", "report"} <= set(seen["--out"])
    assert {"teach", "vlm-noise", "ros run", "ros sim", "ros teach"} <= set(seen["--out"])
    # report's --out is the folder its page goes to (docs/); everywhere else the run directory.
    page_dir = seen["--out"].pop("report")
    assert "page" in page_dir[0]
    for flag in flags:
        assert len(set(seen[flag].values())) == 1, (flag, seen[flag])
    assert next(iter(seen["--workers"].values()))[1] == 1
    assert next(iter(seen["--out"].values()))[0].startswith("Run directory")
    assert next(iter(seen["--seed"].values()))[1] is None  # sim.seed of the config


def test_unknown_override_is_a_bad_input_exit() -> None:
    result = CliRunner().invoke(
        build_app(), ["plan", "x.npz", "--path", "p.csv", "--start", "0,0,0", "--set", "nosuch.field=1"]
    )
    assert result.exit_code == 2
    assert "unknown section 'nosuch'" in result.output


def test_out_naming_a_file_is_a_bad_input_exit(tmp_path, monkeypatch) -> None:
    monkeypatch.chdir(tmp_path)
    (tmp_path / "m.npz").write_bytes(b"")
    res = CliRunner().invoke(
        build_app(),
        ["vlm-noise", "--seeds", "0", "--segment", "grass", "--out", "m.npz", "--json"],
        env=_WIDE,
    )
    assert res.exit_code == 2, res.output
    assert "names the run directory" in res.output


def test_no_command_module_redefines_a_shared_option() -> None:
    """The shared options are defined once (cli/options.py), not copied into commands."""
    from pathlib import Path

    import pivot_nav.cli as cli

    root = Path(cli.__file__).parent
    for f in sorted(root.glob("cmd_*.py")):
        text = f.read_text(encoding="utf-8")
        for flag in ("--workers", "--scheduler", "--seed", "--config", "--set", "--json", "--out"):
            assert f'"{flag}"' not in text, (f.name, flag)
        for name in ("workers", "scheduler", "seed", "assessor", "segment", "fault", "method"):
            assert f"{name}: Annotated[" not in text, (f.name, name)
