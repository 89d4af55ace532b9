"""The report's registry, config-hash cache, failure handling, plug-in hook and rendering (fake experiments)."""

from __future__ import annotations

import json

import numpy as np
import pytest
from PIL import Image

from jugglerl.report import registry
from jugglerl.report.experiment import Experiment, RunContext
from jugglerl.report.render import markdown_table_to_html, write_report
from jugglerl.report.runner import config_key, run_experiments


def make(calls: list, name: str = "toy", fail: bool = False, **kw) -> Experiment:
    def run(cfg: dict, ctx: RunContext) -> dict:
        calls.append(dict(cfg))
        if fail:
            raise RuntimeError("boom")
        ctx.tick("half")
        Image.fromarray(np.full((8, 8, 3), 200, np.uint8)).save(ctx.folder / "fig.png")
        return {"command": f"jugglerl toy --n {cfg['n']}", "seed": cfg["n"], "summary": "s",
                "tables": [{"title": "T", "columns": ["x", "paper"], "rows": [[cfg["n"] * 2, "p <b>"]]}],
                "figures": [{"title": "F", "file": "fig.png"}]}

    return Experiment(name=name, title=name.title(), run=run, full={"n": 3}, quick={"n": 1}, units=lambda c: 2, **kw)


def test_cache_reuses_and_recomputes_on_change(tmp_path):
    calls: list = []
    exp = make(calls)
    first = run_experiments([exp], tmp_path, quick=True, show_progress=False)
    again = run_experiments([exp], tmp_path, quick=True, show_progress=False)
    assert calls == [{"n": 1}] and not first[0].cached and again[0].cached
    assert again[0].result["tables"] == first[0].result["tables"]
    full = run_experiments([exp], tmp_path, quick=False, show_progress=False)  # another config: computed
    assert calls[-1] == {"n": 3} and not full[0].cached and full[0].result["tables"][0]["rows"] == [[6, "p <b>"]]
    run_experiments([exp], tmp_path, quick=True, rerun=["toy"], show_progress=False)
    assert len(calls) == 3
    # the key follows config, version and the input fingerprint
    k = config_key(exp, {"n": 1})
    assert k != config_key(exp, {"n": 2})
    assert k != config_key(make([], version=2), {"n": 1})
    assert k != config_key(make([], fingerprint=lambda c: ["runs/a", 10]), {"n": 1})
    assert (tmp_path / "cache" / "toy" / k / "result.json").is_file()


def test_failure_is_reported_and_not_cached(tmp_path):
    calls: list = []
    exp = make(calls, fail=True)
    out = run_experiments([exp], tmp_path, quick=True, show_progress=False)
    assert out[0].result["error"] == "RuntimeError: boom"
    run_experiments([exp], tmp_path, quick=True, show_progress=False)
    assert len(calls) == 2  # tried again


@pytest.mark.parametrize("damage", ["truncated", "not-utf8", "a-list", "a-folder"])
def test_unreadable_cache_entry_is_recomputed_with_a_note(tmp_path, capsys, damage):
    """A result.json cut short by a kill (or otherwise unreadable) is recomputed, with one note naming it."""
    calls: list = []
    exp = make(calls)
    run_experiments([exp], tmp_path, quick=True, show_progress=False)
    entry = tmp_path / "cache" / "toy" / config_key(exp, {"n": 1}) / "result.json"
    text = entry.read_text()
    if damage == "a-folder":
        entry.unlink()
        entry.mkdir()
    else:
        entry.write_bytes({"truncated": text[: len(text) // 2].encode(), "not-utf8": b"\xff\xfe{}",
                           "a-list": b"[1, 2]"}[damage])
    capsys.readouterr()
    again = run_experiments([exp], tmp_path, quick=True, show_progress=False)
    notes = [line for line in capsys.readouterr().err.splitlines() if "note:" in line]
    assert len(calls) == 2 and not again[0].cached and again[0].result["tables"][0]["rows"] == [[2, "p <b>"]]
    assert len(notes) == 1 and f"cache entry {entry} is unreadable" in notes[0] and "recomputing it" in notes[0]
    assert json.loads(entry.read_text())["seed"] == 1  # rewritten whole
    assert run_experiments([exp], tmp_path, quick=True, show_progress=False)[0].cached and len(calls) == 2


def test_interrupted_cache_write_leaves_no_partial_file(tmp_path, monkeypatch):
    """A kill while result.json is written (here: the write raises after half the text) leaves neither a
    partial result.json nor a temp file, and the next run recomputes the entry."""
    import builtins
    import io

    calls: list = []
    exp = make(calls)
    folder = tmp_path / "cache" / "toy" / config_key(exp, {"n": 1})
    real_open = builtins.open

    class HalfWriter:
        def __init__(self, f):
            self._f = f

        def write(self, text):
            self._f.write(text[: len(text) // 2])
            self._f.flush()
            raise KeyboardInterrupt

        def __getattr__(self, name):
            return getattr(self._f, name)

        def __enter__(self):
            return self

        def __exit__(self, *exc):
            self._f.close()

    def killing_open(file, mode="r", *args, **kwargs):
        f = real_open(file, mode, *args, **kwargs)
        return HalfWriter(f) if "w" in mode and str(file).startswith(str(folder)) and "json" in str(file) else f

    monkeypatch.setattr(builtins, "open", killing_open)
    monkeypatch.setattr(io, "open", killing_open)  # pathlib's write_text
    with pytest.raises(KeyboardInterrupt):
        run_experiments([exp], tmp_path, quick=True, show_progress=False)
    monkeypatch.undo()
    assert sorted(p.name for p in folder.iterdir()) == ["fig.png"]  # no result.json, no temp file
    again = run_experiments([exp], tmp_path, quick=True, show_progress=False)
    assert len(calls) == 2 and not again[0].cached and (folder / "result.json").is_file()


def test_unavailable_experiment_is_skipped(tmp_path):
    calls: list = []
    exp = make(calls, available=lambda: "not built yet")
    out = run_experiments([exp], tmp_path, quick=True, show_progress=False)
    assert calls == [] and out[0].result == {"missing": "not built yet"}


class _EntryPoint:
    """Stands in for an installed plug-in package's entry point."""

    def __init__(self, fn):
        self.load = lambda: fn


def test_plugin_entry_point_hook(monkeypatch):
    groups = []
    replacement = make([], name="bench")

    def entry_points(group):
        groups.append(group)
        return [_EntryPoint(lambda: [make([], name="twin_toy"), replacement])]

    monkeypatch.setattr(registry.metadata, "entry_points", entry_points)
    exps = registry.experiments()
    names = list(exps)
    assert groups == ["jugglerl.report"]
    assert names[:3] == ["eval", "replays", "heights"] and names[-1] == "twin_toy"
    assert exps["bench"] is replacement and names.index("bench") == 5  # a plug-in replaces a built-in in place


def test_builtin_experiments_are_listed_in_report_order():
    from jugglerl.report import builtin
    from jugglerl.twin.experiments import EXPERIMENTS

    assert builtin.TWIN_EXPERIMENTS == EXPERIMENTS
    assert list(registry.experiments()) == ["eval", "replays", "heights", "restitution", "curves", "bench", "deploy",
                                            "sysid", *(f"twin-{n}" for n in EXPERIMENTS), "twin-stress",
                                            "ablations"]
    assert registry.experiments() == registry.experiments()  # the same list every call


def test_names_are_checked():
    with pytest.raises(ValueError, match="name"):
        make([], name="bad name")
    with pytest.raises(ValueError, match="already registered"):
        registry.by_name([make([], name="eval"), make([], name="eval")])
    exp = make([], name="eval")
    assert list(registry.by_name([exp, exp])) == ["eval"]  # the same experiment twice is one entry


def test_render_html_and_markdown(tmp_path):
    calls: list = []
    outs = run_experiments([make(calls), make(calls, name="gone", available=lambda: "absent")], tmp_path / "r",
                           quick=True, show_progress=False)
    html_path, md_path = write_report(outs, tmp_path / "r", quick=True, header={"commit": "abc"})
    page = html_path.read_text()
    assert "data:image/png;base64," in page and "<img" in page and 'src="assets' not in page
    assert "p &lt;b&gt;" in page and "jugglerl toy --n 1" in page and "Not in this report: absent" in page
    md = md_path.read_text()
    assert "| 2 | p <b> |" in md and "![F](assets/toy-fig.png)" in md and (tmp_path / "r/assets/toy-fig.png").is_file()
    assert json.loads((tmp_path / "r/report.json").read_text())["toy"]["seed"] == 1


def test_markdown_table_to_html():
    out = markdown_table_to_html("| a | b |\n|---|---|\n| 1 | 2 |\n\nnote")
    assert "<th>a</th>" in out and "<td>2</td>" in out and "<p>note</p>" in out


def test_run_cli_returns_stdout_and_raises_on_errors():
    from jugglerl.report.runner import _LineTap, run_cli

    assert "sysid" in run_cli(["report", "--list"])
    with pytest.raises(RuntimeError, match="exited 2"):
        run_cli(["report", "--only", "nope"])
    seen: list[str] = []
    tap = _LineTap(seen.append)
    tap.write("a @ 1\rbar\nb @ ")
    tap.write("2\n")
    assert seen == ["bar", "b @ 2"]
