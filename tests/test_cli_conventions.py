"""The command-line conventions every sub-command keeps (README "Command-line conventions").

Most tests walk every (sub-)sub-command's argparse parser, so a new command or flag is checked
without touching this file.
"""

from __future__ import annotations

import argparse
import io
import json
import re
import subprocess
import sys
from pathlib import Path

import pytest

from jugglerl import __version__
from jugglerl.cli import build_parser, main
from jugglerl.commands.options import DEFAULT_THREADS, PRESET_NAMES

REPO = Path(__file__).resolve().parents[1]

LONG_COMMANDS = ("train", "eval", "compare", "bench", "experiment", "report", "sweep")
"""Commands that report progress while they run (so they take --no-progress)."""


def _leaf_parsers(parser: argparse.ArgumentParser, prefix: str = "") -> list[tuple[str, argparse.ArgumentParser]]:
    subs = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    if not subs:
        return [(prefix.strip(), parser)]
    out = []
    for action in subs:
        for name, child in action.choices.items():
            out.extend(_leaf_parsers(child, f"{prefix} {name}"))
    return out


LEAVES = _leaf_parsers(build_parser())
IDS = [name for name, _ in LEAVES]


def _options(parser: argparse.ArgumentParser) -> dict[str, argparse.Action]:
    return {s: a for a in parser._actions for s in a.option_strings if s.startswith("--")}


def test_every_command_is_walked():
    assert {"train", "eval", "play", "bench", "deploy run", "deploy bench", "sysid drag", "sysid params"} <= set(IDS)


def test_version(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["--version"])
    assert exc.value.code == 0
    assert capsys.readouterr().out.strip() == f"jugglerl {__version__}"


def test_help_does_not_import_torch():
    code = ("import sys, jugglerl.cli as c; c.build_parser(); "
            "print(','.join(m for m in ('torch', 'matplotlib', 'onnxruntime', 'rsl_rl') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.strip()
    assert out == "", f"building the --help parsers imported {out}"


def test_names_copied_for_the_parsers_match_the_library():
    from jugglerl.commands.bench import MODES
    from jugglerl.commands.experiment import EXPERIMENT_NAMES
    from jugglerl.physics.bench import MODES as BENCH_MODES
    from jugglerl.task.config import PRESETS
    from jugglerl.twin.experiments import EXPERIMENTS

    assert tuple(sorted(PRESETS)) == PRESET_NAMES
    assert EXPERIMENT_NAMES == EXPERIMENTS and MODES == BENCH_MODES


@pytest.mark.parametrize(("name", "parser"), LEAVES, ids=IDS)
def test_every_option_states_its_default(name, parser):
    for action in parser._actions:
        if not action.option_strings or isinstance(action, (argparse._HelpAction, argparse._StoreTrueAction)):
            continue
        if action.required:
            continue
        assert action.help and "default" in action.help, f"{name} {action.option_strings[0]}: no default in help"


@pytest.mark.parametrize(("name", "parser"), LEAVES, ids=IDS)
def test_one_meaning_per_flag(name, parser):
    opts = _options(parser)
    assert "--rate" not in opts, f"{name}: say which rate (--control-hz, --state-hz, --mocap-hz)"
    assert "--duration" not in opts, f"{name}: durations are --seconds"
    if "--device" in opts:
        assert "auto" in opts["--device"].help, f"{name}: --device auto not documented"
    if "--threads" in opts:
        t = opts["--threads"]
        assert t.default in (DEFAULT_THREADS, None) and f"default {DEFAULT_THREADS}" in t.help, name
    if "--preset" in opts:
        assert tuple(opts["--preset"].choices) == PRESET_NAMES, f"{name}: --preset not validated up front"
    if "--json" in opts:
        assert "'-'" in opts["--json"].help and "stdout" in opts["--json"].help, name
    if "--out" in opts:
        out = opts["--out"]
        assert "FOLDER" in out.help or "FILE" in out.help or out.metavar == "FILE", \
            f"{name}: --out must say whether it is a folder or a file"


@pytest.mark.parametrize(("name", "parser"), LEAVES, ids=IDS)
def test_no_default_output_inside_the_source_tree(name, parser):
    for action in parser._actions:
        if isinstance(action.default, Path):
            first = action.default.parts[0] if action.default.parts else ""
            assert not action.default.is_absolute() and first not in ("docs", "src", "tests"), \
                f"{name} {action.option_strings}: default {action.default} writes into the source tree"


@pytest.mark.parametrize("name", LONG_COMMANDS)
def test_long_commands_take_no_progress(name):
    parser = dict(LEAVES)[name]
    assert "--no-progress" in _options(parser)


def test_json_dash_writes_json_to_stdout_and_text_to_stderr(tmp_path, capsys):
    log = tmp_path / "throws.csv"
    assert main(["sysid", "synth", "throw", "--out", str(log), "--segments", "4"]) == 0
    capsys.readouterr()
    assert main(["sysid", "drag", "--log", str(log), "--json", "-"]) == 0
    cap = capsys.readouterr()
    data = json.loads(cap.out)
    assert data["tracks"] >= 1 and "C_d =" in cap.err
    assert not Path("-").exists()


def test_eval_json_dash_and_no_carriage_returns_off_a_terminal(capsys):
    assert main(["eval", "--episodes", "2", "--seconds", "0.5", "--threads", "1", "--json", "-"]) == 0
    cap = capsys.readouterr()
    assert json.loads(cap.out)["episodes"] == 2
    assert "successful hits" in cap.err and "\r" not in cap.err  # stderr is not a TTY here: no bar redraws


def test_json_file_still_written(tmp_path, capsys):
    log = tmp_path / "throws.csv"
    main(["sysid", "synth", "throw", "--out", str(log), "--segments", "4"])
    assert main(["sysid", "drag", "--log", str(log), "--json", str(tmp_path / "r.json")]) == 0
    assert "C_d =" in capsys.readouterr().out
    assert json.loads((tmp_path / "r.json").read_text())["tracks"] >= 1


def test_progress_is_plain_lines_off_a_terminal():
    from jugglerl.progress import LineProgress, progress

    buf = io.StringIO()
    bar = progress(total=3, desc="train", file=buf)
    assert isinstance(bar, LineProgress)
    bar.interval_s = 0.0
    for _ in range(3):
        bar.update(1)
    bar.close()
    text = buf.getvalue()
    assert "\r" not in text and text.count("\n") >= 3 and "train: 3/3" in text
    quiet = io.StringIO()
    for _ in progress(range(5), file=quiet, enabled=False):
        pass
    assert quiet.getvalue() == ""


def test_progress_is_a_bar_on_a_terminal():
    class Tty(io.StringIO):
        def isatty(self) -> bool:
            return True

    from jugglerl.progress import progress

    buf = Tty()
    for _ in progress(range(3), desc="eval", file=buf):
        pass
    assert "\r" in buf.getvalue()  # tqdm redraws in place


ABSOLUTE = re.compile(r"(?<![\w.])(/work/|/home/[a-z_][\w-]*/|/Users/\w|/root/|[A-Z]:\\Users\\)")


def test_no_absolute_machine_paths_in_committed_files():
    try:
        files = subprocess.run(["git", "ls-files"], cwd=REPO, capture_output=True, text=True, check=True).stdout
    except (OSError, subprocess.CalledProcessError):
        pytest.skip("not a git checkout")
    bad = []
    for rel in files.split():
        path = REPO / rel
        if path.suffix in (".pt", ".png", ".mp4", ".gif", ".onnx") or not path.is_file():
            continue
        try:
            text = path.read_text()
        except UnicodeDecodeError:
            continue
        if rel == "tests/test_cli_conventions.py":
            continue
        bad += [f"{rel}: {m.group(0)}" for m in ABSOLUTE.finditer(text)]
    assert not bad, bad
