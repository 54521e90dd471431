"""The console scripts' help: short, one layout, and every default shown is the one that applies.

Laws: ``jaxloco-train --help`` fits two screens; its config values are those of the preset named
on the same command line (``--preset paper --help-all`` shows 4096 robots, the cpu preset 64);
every config field is listed by ``--help-all`` under the flag tyro reads, with its value; and
``jaxloco-evaluate`` / ``jaxloco-play`` end each option's help with its default.
"""

from __future__ import annotations

import dataclasses
import re

import pytest

from jaxloco.config import PRESETS
from jaxloco.scripts import _help as help_lib
from jaxloco.scripts import evaluate, play
from jaxloco.scripts import train as train_script

SHORT = 100  # lines: "a screen or two"


def _train_help(capsys, *argv: str) -> str:
    assert train_script.main(list(argv)) == 0
    return capsys.readouterr().out


def _default_of(text: str, flag: str) -> str:
    """The ``(default: ...)`` of ``flag`` in argparse help text."""
    start = re.search(rf"^  {re.escape(flag)}(?![\w.-])", text, re.M)
    assert start, f"{flag} not in the help"
    entry = re.split(r"\n  -|\n\n", text[start.end():], maxsplit=1)[0]
    shown = re.findall(r"\(default:\s+([^)]*)\)", entry)
    assert shown, f"{flag} shows no default: {entry!r}"
    return " ".join(shown[-1].split())


def test_train_help_is_short_and_lists_the_sections(capsys):
    text = _train_help(capsys, "--help")
    assert len(text.splitlines()) < SHORT, len(text.splitlines())
    assert "preset 'cpu' (the default" in text
    for section in help_lib.config_sections(PRESETS["cpu"]):
        assert re.search(rf"^  {re.escape(section.name)}\s", text, re.M), section.name
    assert "--ppo.clip-param" not in text  # the fields are behind --help-all / --help-section
    assert "defaults are the paper's" not in text


@pytest.mark.parametrize(("preset", "robots"), [("paper", "4096"), ("cpu", "64")])
def test_help_all_shows_the_named_presets_values(capsys, preset, robots):
    text = _train_help(capsys, "--preset", preset, "--help-all")
    assert _default_of(text, "--num-envs") == robots
    lr = PRESETS[preset].ppo.learning_rate
    assert _default_of(text, "--ppo.learning-rate") == str(lr)
    assert f"preset '{preset}'" in text


def test_no_preset_shows_the_default_presets_values_by_name(capsys):
    text = _train_help(capsys, "--help-section", "top")
    assert "preset 'cpu' (the default" in text
    assert _default_of(text, "--iterations") == str(PRESETS["cpu"].iterations)


def test_help_section_lists_only_that_section(capsys):
    text = _train_help(capsys, "--preset", "paper", "--help-section", "ppo")
    flags = set(re.findall(r"^  (--[\w.-]+)", text, re.M))
    assert flags == {"--ppo." + f.name.replace("_", "-")
                     for f in dataclasses.fields(PRESETS["paper"].ppo)}


def test_an_unknown_section_is_one_error_line(capsys):
    assert train_script.main(["--help-section", "nope"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "'nope'" in err[0] and "'ppo'" in err[0], err


def test_every_field_shown_reads_back_to_the_same_config(capsys):
    # the law: the flags --help-all prints, with the values it prints, parse (by tyro) into the
    # preset itself, so every flag is one tyro reads and every value the preset's
    from jaxloco import cli

    config = PRESETS["paper"]
    text = _train_help(capsys, "--preset", "paper", "--help-all")
    args = []
    for flag in re.findall(r"^  (--[\w.-]+)", text, re.M):
        args += [flag, *_default_of(text, flag).split()]
    assert "--env.terrain.types" in args
    start = cli.apply_overrides(PRESETS["cpu"], ["env.noise=NoiseConfig"])  # cpu's is None
    assert start != config
    assert cli.parse_cli(args, start) == config


@pytest.mark.parametrize("module", [evaluate, play], ids=["evaluate", "play"])
def test_evaluate_and_play_show_every_default(module, capsys):
    with pytest.raises(SystemExit) as exit_:
        module.parse_args(["--help"])
    assert exit_.value.code == 0
    text = capsys.readouterr().out
    options = re.findall(r"^  (--[\w-]+)", text, re.M)
    assert len(options) > 10
    for flag in options:
        if flag != "--help":
            _default_of(text, flag)  # raises where a flag shows none
    if module is evaluate:
        assert _default_of(text, "--num-robots") == "1000"
        assert _default_of(text, "--levels") == "0 1 2 3 4 5 6 7 8 9"


def test_resume_help_shows_the_runs_own_values(capsys, tmp_path):
    from jaxloco import config as config_lib

    config_lib.save_config(dataclasses.replace(PRESETS["cpu"], num_envs=48),
                           tmp_path / "config.json")
    text = _train_help(capsys, "--run-dir", str(tmp_path), "--resume", "--help-section", "top")
    assert _default_of(text, "--num-envs") == "48"
    assert "config.json" in text
