"""The quickstart end to end, small: every artefact it promises exists and is sound."""
import json

import numpy as np
import pytest

from mjxplan.kautham.taskfile import read_taskfile
from mjxplan.quickstart import quickstart


@pytest.mark.slow  # end to end (35-48 s): the default run's 4-minute budget could not hold it
def test_quickstart_end_to_end(tmp_path):
    out = tmp_path / "qs"
    summary = quickstart(out, envs=4, paths_per_env=6, epochs=2, workers=1)
    assert summary["verify_ok"] is True
    assert summary["dataset"]["paths"] == 24
    for name in ("scenes.png", "dataset_paths.png", "eval.json", "quickstart.json"):
        assert (out / name).stat().st_size > 0, name
    assert (out / "encoded" / "native" / "info.json").is_file()
    assert (out / "encoded" / "mpnet" / "obs_cloud" / "obc0.dat").is_file()
    report = json.loads((out / "eval.json").read_text())
    assert report["split"] == "test_unseen" and report["queries"] > 0
    task = read_taskfile(out / "kautham" / "task.xml")
    assert len(task.confs) >= 2 and task.obstacles
    if summary["planned"] != "failed":  # the network's plan is what got decoded
        planned = np.array(json.loads((out / "planned.json").read_text())["path"])
        assert len(task.confs) == len(planned)
