"""Every flag of the user commands, walked from their parsers, with values a user mistypes (inf, nan, 0, -1,
1e9, 10**9, '') and, for path flags, bad paths (an existing folder, a folder nothing can be written in, a
5000-character name, a name that is not UTF-8): each gives one line ``jugglerl CMD: error: ...``, exit 2,
and writes nothing, before any of the command's work starts.

The work itself is replaced by a tripwire (:class:`ReachedWork`), so a value that a command wrongly
accepts fails the test at once instead of running an evaluation or a training; valid values of a flag
are excluded by the short :data:`VALID` list below.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
from pathlib import Path

import pytest

from jugglerl.cli import build_parser, main
from jugglerl.commands.options import path_arg

COMMANDS = ("train", "eval", "play", "export", "compare", "experiment", "report", "view", "curves", "bench",
            "sweep")

VALUES = ("inf", "nan", "0", "-1", "1e9", "1000000000", "")
"""Mistyped values tried on every flag that takes a value."""

PATH_VALUES = ("folder", "read-only", "long", "not-utf8")
"""Bad paths tried on every path flag (see :func:`_bad_path`); output paths get these and '' only (inf, 0,
... are file names)."""

VALID = {
    ("*", "--seed", "0"): "seeds are 0 .. 2**32 - 1",
    ("*", "--seed", "1000000000"): "seeds are 0 .. 2**32 - 1",
    ("*", "--title", "*"): "free text; '' means the default title",
    ("train", "--log-project", "*"): "any non-empty text is a project name",
    ("eval", "--pick", "0"): "episode 0",
    ("eval", "--restitution", "0"): "a ball that does not bounce is a valid (hopeless) task",
    ("compare", "--restitutions", "0"): "as eval --restitution",
    ("*", "--mocap-sigma", "0"): "noise-free mocap",
    ("export", "--check", "0"): "0 skips the check",
    ("bench", "--warmup-steps", "0"): "no warm-up",
    ("bench", "--warmup-iterations", "0"): "no warm-up",
    ("bench", "--sb3-single", "0"): "0 skips the DummyVecEnv",
    ("*", "--out", "folder"): "an existing folder is a valid output FOLDER (the commands whose --out is a FILE "
                              "are checked by test_out_file_flags_reject_a_folder)",
}
"""(command, flag, value) triples a command must accept; '*' matches any command or value."""

SHIPPED_GRID = Path(__file__).resolve().parents[1] / "src" / "jugglerl" / "sweep" / "grids" / "ablations.yaml"
"""A valid grid file: ``sweep``'s positional, so that its flags are what fails."""

OUTPUTS = ("out", "json", "html", "rerun")
"""dests of the output path flags."""

OUT_FILE_COMMANDS = ("export", "view", "curves")
"""Commands whose --out is a FILE (the others' --out is a FOLDER)."""


class ReachedWork(Exception):
    """Raised by the tripwires: the command accepted its arguments and started its work."""


TRIPWIRES = (
    ("jugglerl.evaluation.evaluate", "evaluate"),
    ("jugglerl.viz.trajectory", "rollout"),
    ("jugglerl.viz.trajectory", "rollout_batch"),
    ("jugglerl.training.train", "train"),
    ("jugglerl.deploy.export", "export_onnx"),
    ("jugglerl.evaluation.compare", "compare_sweep"),
    ("jugglerl.twin.experiments", "run_experiment"),
    ("jugglerl.twin.stress", "run_stress"),
    ("jugglerl.report.runner", "run_experiments"),
    ("jugglerl.viz.html_viewer", "write_viewer"),
    ("matplotlib.figure", "Figure"),
    ("jugglerl.physics.bench", "bench_step"),
    ("jugglerl.baseline.bench", "bench_mbpp"),
    ("jugglerl.training.throughput", "measure_training"),
    ("jugglerl.adapters.sb3_bench", "bench_sb3"),
    ("jugglerl.sweep.runners", "prepare"),
    ("jugglerl.sweep.runners", "run_sweep"),
)
"""(module, name) of each command's work; every one raises ReachedWork in these tests."""

BIND_AT_IMPORT = ("jugglerl.twin.plots", "jugglerl.sysid.heatmap", "jugglerl.viz.compare", "jugglerl.viz.plots",
                  "jugglerl.viz.video", "jugglerl.viz.curves", "jugglerl.training.throughput")
"""Modules that bind a tripwired name at import (``from matplotlib.figure import Figure``, ``from
jugglerl.training.train import ...``): a first import while the tripwires are set would keep the tripwire."""


def _subparsers() -> dict[str, argparse.ArgumentParser]:
    parser = build_parser()
    action = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return {name: action.choices[name] for name in COMMANDS}


PARSERS = _subparsers()


def _takes_value(action: argparse.Action) -> bool:
    return action.nargs != 0 and not isinstance(action, argparse._HelpAction)


def _is_path(action: argparse.Action) -> bool:
    return action.type is path_arg or action.dest == "json"


def _flag(action: argparse.Action) -> str:
    return action.option_strings[0] if action.option_strings else action.dest


def _valid(command: str, flag: str, value: str) -> bool:
    return any((c, f, v) in VALID for c in (command, "*") for f in (flag,) for v in (value, "*"))


def _cases() -> list[tuple[str, str, str]]:
    cases = []
    for command, parser in PARSERS.items():
        for action in parser._actions:
            if not _takes_value(action) or (not action.option_strings and action.choices):
                continue  # flags without a value; positional choices (argparse checks them)
            flag = _flag(action)
            if action.dest in OUTPUTS:  # any name is a file name: inf, 0 ... are valid ones
                values = ("", *PATH_VALUES)
            else:
                values = VALUES + (PATH_VALUES if _is_path(action) else ())
            cases += [(command, flag, v) for v in values if not _valid(command, flag, v)]
    return cases


CASES = _cases()


@pytest.fixture(scope="module")
def inputs(tmp_path_factory):
    """A trajectory file, a training run folder, an existing folder and a folder nothing can be written in."""
    from jugglerl.registry import make_task
    from jugglerl.training.checkpoints import load_policy
    from jugglerl.viz.trajectory import rollout

    root = tmp_path_factory.mktemp("inputs")
    traj = rollout(load_policy("default", preset="real"), make_task("real"), seconds=0.2, seed=0)
    run = root / "run"
    run.mkdir()
    (run / "curve.csv").write_text("iteration,env_steps,wall_s,env_steps_per_s,mean_successful_hits,"
                                   "smoothed_successful_hits,action_std\n1,1000,10,100,1.0,1.0,0.5\n")
    folder = root / "folder"
    folder.mkdir()
    locked = root / "locked"
    locked.mkdir()
    immutable = subprocess.run(["chattr", "+i", str(locked)], capture_output=True).returncode == 0
    if not immutable:
        locked.chmod(0o555)
    yield {"traj": traj.save_npz(root / "ep.npz"), "run": run, "folder": folder, "locked": locked,
           "immutable": immutable}
    if immutable:
        subprocess.run(["chattr", "-i", str(locked)], check=True)


@pytest.fixture
def tripwires(monkeypatch):
    import importlib

    def trip(*args, **kwargs):
        raise ReachedWork

    for module in BIND_AT_IMPORT:  # imported first, so none of them binds a tripwire for later tests
        importlib.import_module(module)
    for module, name in TRIPWIRES:
        try:
            mod = importlib.import_module(module)
        except ImportError:
            continue
        monkeypatch.setattr(mod, name, trip)


def _base(command: str, inputs: dict[str, Path]) -> list[str]:
    """Valid positionals and required flags of ``command`` (each would start the work)."""
    return {"export": ["export", "--out", "p.onnx"], "compare": ["compare", "heights"],
            "experiment": ["experiment", "real-world"], "view": ["view", str(inputs["traj"])],
            "curves": ["curves", str(inputs["run"])], "sweep": ["sweep", str(SHIPPED_GRID)]}.get(command, [command])


def _bad_path(kind: str, inputs: dict[str, Path]) -> str:
    return {"folder": str(inputs["folder"]), "read-only": str(inputs["locked"] / "sub" / "x.json"),
            "long": "x" * 5000, "not-utf8": "\udcff.json"}[kind]


def _argv(command: str, flag: str, value: str, inputs: dict[str, Path]) -> list[str]:
    if value in PATH_VALUES:
        value = _bad_path(value, inputs)
    base = _base(command, inputs)
    if not flag.startswith("--"):  # a positional: replace the base's
        return [base[0], value]
    if flag in base:
        base = base[:base.index(flag)] + base[base.index(flag) + 2:]
    return [*base, flag, value]


def _one_line_error(argv: list[str], capsys) -> tuple[int, str]:
    try:
        code = main(argv)
    except SystemExit as exc:  # argparse
        code = exc.code
    except ReachedWork:
        pytest.fail(f"jugglerl {' '.join(argv)!r}: accepted, the command's work started")
    return code, capsys.readouterr().err


DEFAULT_RUN_VALUES = ("nan", "1e9", "", "folder")
"""Values every flag meets in the default test run (non-finite, too large, empty, a folder); the others
(inf, 0, -1, 10**9, a read-only folder, a long or non-UTF-8 name) run with ``-m slow`` (CI runs both)."""


@pytest.mark.parametrize(("command", "flag", "value"),
                         [pytest.param(c, f, v, marks=() if v in DEFAULT_RUN_VALUES else pytest.mark.slow)
                          for c, f, v in CASES], ids=[f"{c} {f} {v!r}" for c, f, v in CASES])
def test_bad_flag_values_are_one_line_errors(command, flag, value, inputs, tripwires, tmp_path, monkeypatch,
                                             capsys):
    if value == "read-only" and not inputs["immutable"] and _root():
        pytest.skip("no immutable folders here, and root writes into a read-only one")
    monkeypatch.chdir(tmp_path)
    before = sorted(inputs["traj"].parent.rglob("*"))
    argv = _argv(command, flag, value, inputs)
    code, err = _one_line_error(argv, capsys)
    lines = err.strip().splitlines()
    assert code == 2, (argv, code, err)
    assert len(lines) == 1 and lines[0].startswith(f"jugglerl {command}: error: "), err
    assert len(lines[0]) < 400, lines[0]
    assert list(tmp_path.iterdir()) == [], f"{argv}: wrote {list(tmp_path.iterdir())}"
    assert sorted(inputs["traj"].parent.rglob("*")) == before, f"{argv}: wrote beside its inputs"


def test_every_command_and_flag_is_walked():
    walked = {(c, f) for c, f, _ in CASES}
    assert {c for c, _ in walked} == set(COMMANDS)
    for command, flag in [("eval", "--mocap-sigma"), ("eval", "--json"), ("eval", "--html"), ("play", "--out"),
                          ("experiment", "--cap"), ("experiment", "--trials"), ("bench", "--repeats"),
                          ("export", "--check"), ("view", "trajectories"), ("curves", "runs")]:
        assert (command, flag) in walked, (command, flag)


@pytest.mark.parametrize("command", COMMANDS)
def test_path_flags_reject_empty_paths(command):
    """A path flag is ``type=path_arg`` (or --json): Path('') would be the current folder."""
    for action in PARSERS[command]._actions:
        if action.type is Path:
            pytest.fail(f"{command} {_flag(action)}: type=Path accepts ''; use options.path_arg")


@pytest.mark.parametrize("command", OUT_FILE_COMMANDS)
def test_out_file_flags_reject_a_folder(command, inputs, tripwires, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    code, err = _one_line_error(_argv(command, "--out", "folder", inputs), capsys)
    assert code == 2 and err.startswith(f"jugglerl {command}: error: --out ") and "is a folder" in err, err


def test_the_flags_output_files_are_checked_before_the_evaluation(tripwires, tmp_path, monkeypatch, capsys):
    """--json and --html that cannot be written fail before the evaluation (not after an hour of it)."""
    monkeypatch.chdir(tmp_path)
    (tmp_path / "f").write_text("")
    for flag in ("--json", "--html"):
        for bad, why in ((str(tmp_path), "is a folder"), (str(tmp_path / "f" / "x"), "is not a folder"),
                         ("y" * 300 + ".json", "longer than")):
            code, err = _one_line_error(["eval", "--episodes", "100000", flag, bad], capsys)
            assert code == 2 and why in err and err.count("\n") == 1, err


def test_experiment_json_lines_are_valid_json(tmp_path, monkeypatch, capsys):
    """write_json writes null for NaN and infinity (an apex error without a hit), never a bare NaN."""
    import json

    from jugglerl.commands.options import write_json

    write_json("-", {"a": float("nan"), "b": [1.0, float("inf")], "c": {"d": -float("inf")}, "e": 2})
    out = capsys.readouterr().out
    assert json.loads(out, parse_constant=lambda c: pytest.fail(f"bare {c}")) == \
        {"a": None, "b": [1.0, None], "c": {"d": None}, "e": 2}
    write_json(tmp_path / "r.json", [float("nan")])
    assert json.loads((tmp_path / "r.json").read_text()) == [None]


def test_eval_json_without_hits_is_valid_json(capsys):
    """An episode too short for a hit has no apex error: null in the JSON, not NaN."""
    import json

    assert main(["eval", "--episodes", "1", "--seconds", "0.1", "--json", "-"]) == 0
    data = json.loads(capsys.readouterr().out, parse_constant=lambda c: pytest.fail(f"bare {c}"))
    assert data["mean_apex_error_m"] is None


def test_os_errors_are_one_line(tmp_path, monkeypatch, capsys):
    """An OSError the checks could not foresee (here: the folder vanishes under the command) is one line
    naming the path, not a traceback; a bug (any other exception) still is a traceback."""
    def fail(*args, **kwargs):
        raise PermissionError(13, "Permission denied", str(tmp_path / "x.png"))

    monkeypatch.setattr("jugglerl.viz.curves.plot_curves", fail)
    assert main(["curves", str(tmp_path), "--out", str(tmp_path / "x.png")]) == 2
    err = capsys.readouterr().err
    assert err == f"jugglerl curves: error: {tmp_path / 'x.png'}: Permission denied\n", err

    def bug(*args, **kwargs):
        raise KeyError("bug")

    monkeypatch.setattr("jugglerl.viz.curves.plot_curves", bug)
    with pytest.raises(KeyError):
        main(["curves", str(tmp_path), "--out", str(tmp_path / "x.png")])


def test_a_non_utf8_name_in_a_real_process(tmp_path):
    """In a process whose stdout is strict UTF-8, a non-UTF-8 --json name used to be written and then fail
    on the 'wrote' line; it is refused before anything is written."""
    import os

    env = {**os.environ, "PYTHONIOENCODING": "utf-8:strict"}
    argv = [sys.executable, "-m", "jugglerl.cli", "eval", "--episodes", "1", "--seconds", "0.1", "--json"]
    proc = subprocess.run([os.fsencode(a) for a in argv] + [b"\xff.json"], capture_output=True, cwd=tmp_path,
                          env=env, timeout=120)
    err = proc.stderr.decode("utf-8", "replace").strip().splitlines()
    assert proc.returncode == 2 and len(err) == 1 and "not valid UTF-8" in err[0], err
    assert list(tmp_path.iterdir()) == []


def _root() -> bool:
    import os

    return hasattr(os, "geteuid") and os.geteuid() == 0
