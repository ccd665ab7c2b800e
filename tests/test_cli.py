import argparse
import re
import signal
import subprocess
import sys
import time
import types
from pathlib import Path

import pytest
import tomllib
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import safewalk.cli
from safewalk.analysis import render
from safewalk.cli import main
from safewalk.cli.main import build_parser
from safewalk.scenario import Scenario, load_scenario, scenario_from_dict


def one_error_line(capsys, code, argv):
    assert main(argv) == code
    captured = capsys.readouterr()
    lines = captured.err.splitlines()
    assert len(lines) == 1, captured.err
    assert lines[0].startswith("safewalk: error: ")
    assert "Traceback" not in captured.err
    return lines[0]


@pytest.fixture
def fake_runner(monkeypatch):
    calls = []
    runner = types.ModuleType("safewalk.runner")

    def run_episode(scenario, **kwargs):
        calls.append(("run", scenario, kwargs))
        return {"status": "fell", "goal_error_m": 1.23456, "time_to_goal_s": None,
                "saturation_fraction": 0.0125, "real_time_factor": 3.5}

    def bench(scenario, **kwargs):
        calls.append(("bench", scenario, kwargs))
        return {"steps": 100, "ratio": 0.25, "rtf_raw": 18.0, "rtf_stack": 4.5}

    runner.run_episode = run_episode
    runner.bench = bench
    monkeypatch.setitem(sys.modules, "safewalk.runner", runner)
    return calls


def test_scenario_show_prints_resolved_toml(capsys):
    assert main(["scenario", "show", "paper"]) == 0
    out = capsys.readouterr().out
    assert scenario_from_dict(tomllib.loads(out)) == load_scenario("paper")
    assert "[controller.hlip]" in out


def test_scenario_show_with_overrides(capsys):
    assert main(["scenario", "show", "paper", "--set", "obstacles.heavy.mass_kg=20"]) == 0
    data = tomllib.loads(capsys.readouterr().out)
    assert {o["name"]: o["mass_kg"] for o in data["obstacles"]}["heavy"] == 20.0


def test_scenario_list(capsys):
    assert main(["scenario", "list"]) == 0
    assert {"flat", "paper", "step_in_place"} <= set(capsys.readouterr().out.split())


def test_unknown_scenario_is_usage_error(capsys):
    line = one_error_line(capsys, 2, ["run", "nosuch"])
    assert "nosuch" in line and "paper" in line


@pytest.mark.parametrize(
    "argv",
    [[], ["frobnicate"], ["run"], ["run", "flat", "--method", "magic"],
     ["run", "flat", "--seed", "-3"], ["run", "flat", "--seed", "x"],
     ["run", "flat", "--set", "goal=[1.0,nan]"], ["run", "flat", "--set", "goal"],
     ["scenario"], ["scenario", "show", "paper", "--set", "controller.hlip.tssp=1"],
     ["scenario", "show", "missing/file.toml"], ["bench", "--seconds", "0"],
     ["bench", "--seconds", "nan"], ["run", "flat", "--bogus"]],
)
def test_bad_input_is_one_line_exit_2(capsys, fake_runner, argv):
    one_error_line(capsys, 2, argv)
    assert fake_runner == []


@pytest.mark.parametrize(("argv", "hint"), [
    (["run", "papr"], "unknown scenario 'papr' (did you mean 'paper'?)"),
    (["run", "flat", "--method", "cfb"], "invalid choice: 'cfb' (choose from 'baseline', 'cbf', "
     "'cbf-dob'); did you mean 'cbf'?"),
    (["sweep", "flat", "--n", "2", "--method", "cbf-dbo", "--out", "x"],
     "did you mean 'cbf-dob'?"),
    (["rnu", "flat"], "did you mean 'run'?"),
    (["scenario", "shwo", "paper"], "did you mean 'show'?"),
    (["scenario", "show", "paper", "--set", "obstacles.hevy.mass_kg=1"], "did you mean 'heavy'?"),
])
def test_misspelt_names_get_a_did_you_mean(capsys, fake_runner, argv, hint):
    assert hint in one_error_line(capsys, 2, argv)
    assert fake_runner == []


def test_unknown_key_message_has_hint(capsys):
    line = one_error_line(capsys, 2, ["scenario", "show", "flat", "--set", "duraton_s=3"])
    assert "did you mean 'duration_s'" in line


def test_toml_syntax_error_is_one_line_at_the_line_of_the_unclosed_value(
        capsys, fake_runner, tmp_path):
    path = tmp_path / "s.toml"
    path.write_text('name = "t"\nduration_s = 10.0\nstart = [0.0, 0.0]\nstart_yaw = 0.0\n'
                    "goal = [3.2, 0.0\n[perception]\n")
    line = one_error_line(capsys, 2, ["run", str(path)])
    assert line == (f"safewalk: error: {path}:5: invalid TOML: Unclosed array (noticed at line 6, "
                    "column 1)")
    assert fake_runner == []


def test_run_calls_runner_and_prints_summary(capsys, fake_runner, tmp_path):
    out = tmp_path / "out"
    argv = ["run", "paper", "--method", "cbf", "--out", str(out), "--seed", "3", "--video",
            "--quiet", "--set", "duration_s=5"]
    assert main(argv) == 0
    ((kind, scenario, kwargs),) = fake_runner
    assert kind == "run" and isinstance(scenario, Scenario) and scenario.duration_s == 5.0
    assert kwargs.pop("video") is render.VideoRecorder
    assert kwargs == {"method": "cbf", "seed": 3, "out_dir": out,
                      "progress": False}
    text = capsys.readouterr().out
    assert "status: fell" in text and "goal error: 1.235 m" in text
    assert "time to goal: n/a" in text and "saturation: 1.25 % of ticks" in text
    assert "real-time factor: 3.50x" in text and str(out) in text


def test_run_video_prints_the_rendering_time_apart(capsys, fake_runner, monkeypatch, tmp_path):
    def run_episode(scenario, **kwargs):
        return {"status": "timeout", "real_time_factor": 3.5, "render_time_s": 12.34}

    monkeypatch.setattr(sys.modules["safewalk.runner"], "run_episode", run_episode)
    assert main(["run", "flat", "--video", "--quiet", "--out", str(tmp_path)]) == 0
    lines = capsys.readouterr().out.splitlines()
    rtf = lines.index("real-time factor: 3.50x")
    assert lines[rtf + 1] == "rendered video in 12.3 s"


def test_run_help_gives_the_video_size_and_rate(capsys):
    from safewalk.cli.commands import RUN_VIDEO_FPS, RUN_VIDEO_SIZE

    # The help's figures are written out (no MuJoCo at parse time): they must be the recorder's.
    assert RUN_VIDEO_SIZE == render.DEFAULT_SIZE and RUN_VIDEO_FPS == render.DEFAULT_FPS
    assert main(["run", "--help"]) == 0
    text = " ".join(capsys.readouterr().out.split())
    assert "640x480 px at 30 frames per simulated second" in text


def test_run_default_out_dir(capsys, fake_runner):
    assert main(["run", "flat"]) == 0
    (_, _, kwargs), = fake_runner
    assert kwargs["out_dir"] == Path("results") / "flat-baseline-0"
    assert kwargs["progress"] is True and kwargs["video"] is None


def test_run_out_is_a_file(capsys, fake_runner, tmp_path):
    path = tmp_path / "f"
    path.write_text("")
    one_error_line(capsys, 2, ["run", "flat", "--out", str(path)])


def test_model_not_found_is_exit_1(capsys, fake_runner, monkeypatch):
    model = types.ModuleType("safewalk.robots.cassie.model")

    class ModelNotFoundError(RuntimeError):
        pass

    def run_episode(scenario, **kwargs):
        raise ModelNotFoundError("Cassie model not found;\nset MENAGERIE_ROOT")

    model.ModelNotFoundError = ModelNotFoundError
    monkeypatch.setitem(sys.modules, "safewalk.robots.cassie.model", model)
    monkeypatch.setattr(sys.modules["safewalk.runner"], "run_episode", run_episode)
    line = one_error_line(capsys, 1, ["run", "flat"])
    assert "MENAGERIE_ROOT" in line


def test_missing_model_under_a_relative_root_is_one_line_naming_the_folder(
        capsys, fake_runner, monkeypatch, tmp_path):
    from safewalk.robots.cassie.model import cassie_dir

    tmp_path = tmp_path.resolve()
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("MENAGERIE_ROOT", "menagerie")
    # The real model lookup behind the fake runner: no simulation, only the folder search.
    monkeypatch.setattr(sys.modules["safewalk.runner"], "run_episode",
                        lambda scenario, **kwargs: cassie_dir())
    line = one_error_line(capsys, 1, ["run", "flat"])
    assert line.startswith("safewalk: error: cannot start the simulation: cannot load the Cassie "
                           f"model: no folder 'agility_cassie/' in {tmp_path / 'menagerie'} "
                           "(from MENAGERIE_ROOT=menagerie);")


def test_missing_runner_is_exit_1(capsys, monkeypatch):
    monkeypatch.setitem(sys.modules, "safewalk.runner", None)
    assert "cannot start" in one_error_line(capsys, 1, ["run", "flat"])


def test_bench_prints_key_value_lines(capsys, fake_runner):
    assert main(["bench", "--seconds", "2"]) == 0
    ((kind, scenario, kwargs),) = fake_runner
    assert kind == "bench" and scenario.name == "flat"
    assert kwargs == {"seconds": 2.0, "repeats": 3, "method": "baseline", "profile": False}
    lines = capsys.readouterr().out.splitlines()
    assert lines == ["rtf_stack: 4.5", "rtf_raw: 18", "ratio: 0.25", "steps: 100"]


def test_bench_profile_prints_the_stage_table(capsys, fake_runner, monkeypatch):
    runner = sys.modules["safewalk.runner"]

    def bench(scenario, **kwargs):
        return {"ratio": 0.5, "profile": {"rtf_profiled": 4.0,
                                          "us_per_step": {"physics": 30.0, "joint PD": 10.0},
                                          "share": {"physics": 0.75, "joint PD": 0.25}}}

    monkeypatch.setattr(runner, "bench", bench)
    assert main(["bench", "paper", "--method", "cbf-dob", "--profile"]) == 0
    out = capsys.readouterr().out.splitlines()
    assert out[0] == "ratio: 0.5" and "4x" in out[1]
    assert out[2].split() == ["physics", "30.0", "us", "75.0", "%"]
    assert out[-1].split() == ["total", "40.0", "us", "100.0", "%"]


def test_help_exits_zero(capsys):
    assert main(["--help"]) == 0
    assert "run" in capsys.readouterr().out


def test_scenario_show_does_not_import_mujoco():
    code = ("import sys; from safewalk.cli import main; "
            "assert main(['scenario', 'show', 'paper']) == 0; "
            "assert 'mujoco' not in sys.modules")
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                            timeout=60)
    assert result.returncode == 0, result.stderr


# Every numeric option of every command, with the base arguments the command needs.
NUMERIC_OPTIONS = [
    (["run", "paper"], "--seed"), (["compare", "paper"], "--seed"),
    (["compare", "paper"], "--workers"), (["compare", "paper"], "--video-fps"),
    (["compare", "paper"], "--video-size"), (["estimate", "paper"], "--seed"),
    (["view", "paper"], "--seed"), (["bench"], "--seconds"), (["bench"], "--repeats"),
    (["sweep", "paper", "--method", "cbf", "--out", "unused", "--n", "2"], "--workers"),
    (["sweep", "paper", "--method", "cbf", "--out", "unused", "--workers", "1"], "--n"),
    (["sweep", "paper", "--method", "cbf", "--out", "unused", "--n", "2"], "--seed"),
    (["margin"], "--n"), (["margin"], "--validate"), (["margin"], "--workers"),
    (["margin"], "--seed"),
]


@settings(max_examples=150, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(case=st.sampled_from(NUMERIC_OPTIONS),
       value=st.one_of(st.integers(max_value=-1).map(str),
                       st.sampled_from(["", "x", "1.5.2", "nan", "inf", "-inf", "1e999", "0x",
                                        "--", "1,2", "²"]),
                       st.text(alphabet="abcxyz!@#%", min_size=1, max_size=6)))
def test_bad_numeric_option_is_one_error_line_naming_it(case, value, capsys):
    base, option = case
    line = one_error_line(capsys, 2, [*base, f"{option}={value}"])
    assert f"argument {option}" in line


# A child whose command is inside a C-to-Python callback when SIGTERM comes (as numba's
# compiler is, through llvmlite): the handler's exception is swallowed there, so the CLI must
# re-send the signal until the command unwinds, and keep Python's "Exception ignored" report
# of the swallowed one off stderr.
SIGTERM_IN_CALLBACK = """
import ctypes, pathlib, sys, time
import safewalk.cli.commands as commands
from safewalk.cli import main

def slow():
    pathlib.Path(sys.argv[1]).touch()
    time.sleep(1.5)

callback = ctypes.CFUNCTYPE(None)(slow)

def command(args):
    callback()
    time.sleep(60)  # only a re-sent SIGTERM ends this early
    return 0

commands._cmd_scenario_list = command
sys.exit(main(["scenario", "list"]))
"""


def test_sigterm_swallowed_in_a_callback_is_sent_again(tmp_path):
    ready = tmp_path / "ready"
    process = subprocess.Popen([sys.executable, "-c", SIGTERM_IN_CALLBACK, str(ready)],
                               stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 60
    while not ready.exists():
        assert process.poll() is None and time.monotonic() < deadline
        time.sleep(0.01)
    start = time.monotonic()
    process.send_signal(signal.SIGTERM)
    _, err = process.communicate(timeout=30)
    assert process.returncode == 143 and err == "safewalk: error: terminated\n"
    assert time.monotonic() - start < 10


# A child whose command drops objects whose finalisers raise: a termination swallowed there is
# silent, any other error in a finaliser is still reported.
UNRAISABLE_IN_FINALISERS = """
import sys
import safewalk.cli.commands as commands
from safewalk.cli import main

cli_main = sys.modules["safewalk.cli.main"]  # the module, which the package's `main` shadows

class Raises:
    def __init__(self, error):
        self.error = error
    def __del__(self):
        raise self.error

def command(args):
    Raises(cli_main._Terminated())
    Raises(ValueError("a finaliser's own bug"))
    return 0

commands._cmd_scenario_list = command
sys.exit(main(["scenario", "list"]))
"""


def test_only_a_swallowed_termination_is_kept_off_stderr():
    done = subprocess.run([sys.executable, "-c", UNRAISABLE_IN_FINALISERS],
                          capture_output=True, text=True, timeout=60)
    assert done.returncode == 0
    assert done.stderr.count("Exception ignored") == 1
    assert "a finaliser's own bug" in done.stderr and "_Terminated" not in done.stderr


# --------------------------------------------------------------------------------------------
# The README's command-line documentation against the real parser
# --------------------------------------------------------------------------------------------

README = Path(__file__).resolve().parents[1] / "README.md"


def readme_section(title: str) -> str:
    """The text of a README section, from its heading to the next heading of its level."""
    text = README.read_text(encoding="utf-8")
    level = title.split(" ", 1)[0]
    start = text.index(f"\n{title}\n") + len(title) + 2
    end = text.find(f"\n{level} ", start)
    return text[start:] if end < 0 else text[start:end]


def test_quick_start_says_how_to_find_the_model_before_its_three_commands():
    section = readme_section("## Quick start")
    before, fence, rest = section.partition("```\n")
    commands, _, after = rest.partition("```")
    assert fence and commands.splitlines() == [
        'pip install -e ".[test]"', "safewalk run paper --method cbf --out results/paper",
        "pytest"]
    # A newcomer offline needs MENAGERIE_ROOT before the second command, not after it.
    assert "export MENAGERIE_ROOT=" in before and "MENAGERIE_ROOT" not in after


def test_readme_gives_the_video_size_and_rate_of_run():
    width, height = render.DEFAULT_SIZE
    text = " ".join(readme_section("## The `safewalk` command").split())
    assert (f"`--video` also writes `DIR/video.mp4` from the tracking camera: {width}×{height} px "
            f"at {render.DEFAULT_FPS:g} frames per simulated second") in text
    assert "`rendered video in X s`" in text


def synopsis_entries(text: str) -> dict[str, str]:
    """Each ``safewalk COMMAND ...`` usage entry of a synopsis (continuation lines joined)."""
    entries: dict[str, str] = {}
    current = None
    for line in text.splitlines():
        words = line.split()
        if words[:1] == ["safewalk"]:
            command = " ".join(w for w in words[1:3] if w.isalpha() and w.islower())
            current = command
            entries[current] = line
        elif current is not None and words and words[0].startswith(("[", "-")):
            entries[current] += " " + line.strip()
        else:
            current = None
    return entries


def parser_of(command: str) -> argparse.ArgumentParser:
    parser = build_parser()
    for word in command.split():
        sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
        parser = sub.choices[word]
    return parser


def usage_of(parser: argparse.ArgumentParser) -> tuple[dict[str, bool], list[bool]]:
    """Options (required or not) and positionals (optional or not) of a subcommand."""
    options = {action.option_strings[-1]: action.required for action in parser._actions
               if action.option_strings and "--help" not in action.option_strings}
    positionals = [action.nargs == "?" for action in parser._actions
                   if not action.option_strings and action.nargs != argparse.PARSER]
    return options, positionals


def documented_usage(entry: str) -> tuple[dict[str, bool], list[bool]]:
    options = {m.group(2): not m.group(1) for m in re.finditer(r"(\[?)(--[a-z][a-z-]*)", entry)}
    positionals = [bool(m.group(1)) for m in re.finditer(r"(\[?)SCENARIO\b", entry)]
    return options, positionals


SYNOPSES = {
    "README": lambda: readme_section("## The `safewalk` command").split("```")[1],
    "safewalk.cli docstring": lambda: safewalk.cli.__doc__.split("Subcommands::", 1)[1],
}


@pytest.mark.parametrize("where", SYNOPSES)
def test_synopsis_lists_every_command_with_its_real_options(where):
    entries = synopsis_entries(SYNOPSES[where]())
    commands = {"run", "compare", "sweep", "estimate", "scenario list", "scenario show",
                "bench", "margin", "capability", "view"}
    assert set(entries) == commands
    # Each option of the parser, [bracketed] exactly when it is optional, and no other.
    wrong = [entry for command, entry in entries.items()
             if documented_usage(entry) != usage_of(parser_of(command))]
    assert wrong == []


def test_sweep_methods_given_twice_are_both_run():
    args = build_parser().parse_args(["sweep", "paper", "--n", "2", "--out", "x", "--method",
                                      "cbf", "--method", "cbf-dob", "baseline"])
    assert args.method == ["cbf", "cbf-dob", "baseline"]
