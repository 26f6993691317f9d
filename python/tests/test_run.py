"""sherd.run: the whole pipeline on the demo's small synthetic capture, as `sherd run`, with
progress events from the stages and their steps, and a resume that reuses every stage."""

from __future__ import annotations

from pathlib import Path

import sherd
from conftest import run_cli


def test_run_small_capture_and_resume(sherd_cli, tmp_path):
    run_cli(sherd_cli, "demo", "--small", "--capture-only", "-o", str(tmp_path / "demo"))
    artefact, out = tmp_path / "demo" / "artefact", tmp_path / "out"
    events = []
    summary = sherd.run(artefact, out, threads=2, progress=lambda *e: events.append(e))
    stages = {s["stage"]: s["status"] for s in summary["stages"]}
    assert len(stages) == 12 and stages["02_sparse"] == "done" and stages["07_texture"] == "done"
    for key in ("model", "fused_cloud", "mesh", "textured_glb", "report"):
        assert summary[key] and Path(summary[key]).exists(), key
    seen = {(e[0], e[1]) for e in events}
    assert ("run", "02_sparse") in seen and ("sparse", "mapping") in seen
    assert ("densify", "depth maps") in seen and ("texture", "bake") in seen

    again = sherd.run(artefact, out, threads=2)
    redone = [s["stage"] for s in again["stages"] if s["status"] == "done"]
    # The report is rendered anew each run; every other stage is reused.
    assert redone in ([], ["12_report"]), redone
