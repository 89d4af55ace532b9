"""The stress plot's envelope panel: each twin at its racket tilt, coloured by its loop latency, crashes marked."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")

from jugglerl.twin.plots import plot_stress  # noqa: E402


def _point(ratio, crashes=0):
    return {"ratio": ratio, "crashes": crashes, "mean": 90.0 * (ratio or 0.0)}


def test_envelope_panel_places_twins_at_their_tilt_and_marks_crashes(tmp_path, monkeypatch):
    env = [{"values": {"racket_tilt_deg": t, "mocap_latency_ms": m, "compute_latency_ms": 2.0,
                       "command_latency_ms": 2.0},
            "results": {"policy": _point(r, c), "mbpp": _point(None)}}
           for t, m, r, c in ((0.5, 3.0, 0.95, 0), (2.6, 13.0, 0.3, 2), (1.2, 8.0, 0.8, 0))]
    result = {"protocol": {"nominal_target": 0.75, "controllers": ["policy", "mbpp"]},
              "nominal": {"policy": {"mean": 90.0}, "mbpp": {"mean": 0.0}}, "axes": {}, "envelope": env}
    import matplotlib.pyplot as plt

    seen = {}
    real_savefig = matplotlib.figure.Figure.savefig

    def capture(fig, *a, **k):
        seen["fig"] = fig
        return real_savefig(fig, *a, **k)

    monkeypatch.setattr(matplotlib.figure.Figure, "savefig", capture)
    path = plot_stress(result, tmp_path / "s.png")
    assert path.stat().st_size > 1000
    ax = seen["fig"].axes[0]
    assert ax.get_xlabel() == "racket tilt std (deg)" and "3 twins" in ax.get_title()
    pos = ax.collections[0].get_offsets()
    assert [list(map(float, xy)) for xy in pos] == [[0.5, 0.95], [2.6, 0.3], [1.2, 0.8]]
    assert list(ax.collections[0].get_array()) == [7.0, 17.0, 12.0]  # extra loop latency, ms
    labels = [t.get_text() for t in ax.texts]
    assert labels.count("2") == 1 and {"#0", "#1", "#2"} <= set(labels)  # the crash count beside twin 1
    plt.close("all")
