"""Kautham <Benchmark> files -> OMPL benchmark logs (read back by OMPL's own statistics script)."""
from __future__ import annotations

import sqlite3
from pathlib import Path

import pytest

from mjxplan.cli import main

MAZE = Path(__file__).resolve().parents[1].parent / "shared" / "kautham-more" / "demos" / "OMPL_geo_demos" / "Cube_Maze_R2"
needs = pytest.mark.skipif(not MAZE.is_dir(), reason="../shared/kautham-more is absent")


def _bench(tmp_path, problems, extra="") -> Path:
    rows = "\n".join(f'  <Problem File="{p}" PlannerAlias="{a}"/>' for p, a in problems)
    f = tmp_path / "bench.xml"
    f.write_text(f'<Benchmark Name="exp">\n{rows}\n  <Parameter Name="maxTime" Value="0.5"/>\n'
                 f'  <Parameter Name="runCount" Value="2"/>\n  <Parameter Name="filename" Value="res.log"/>\n'
                 f'{extra}</Benchmark>\n')
    return f


@needs
def test_benchmark_writes_an_ompl_log_and_summary(tmp_path, capsys):
    f = _bench(tmp_path, [(MAZE / "OMPL_PRM_bigcube-maze2D_R2_g.xml", "PRMgau"),
                          (MAZE / "OMPL_pRRT_bigcube-maze2D_R2.xml", "pRRT")])
    out = tmp_path / "out"
    assert main(["benchmark", str(f), "--runs", "1", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "PRMgau" in text and "pRRT" in text and "success" in text
    log = out / "res.log"
    assert log.is_file() and (out / "res.png").is_file()
    lines = log.read_text().splitlines()
    assert lines[1] == "Experiment exp" and "0.5 seconds per run" in lines and "1 runs per planner" in lines
    from ompl.ompl_benchmark_statistics import readBenchmarkLog

    db = tmp_path / "b.db"
    readBenchmarkLog(str(db), [str(log)], False)
    con = sqlite3.connect(db)
    assert sorted(n for (n,) in con.execute("select name from plannerConfigs")) == ["PRMgau", "pRRT"]
    assert con.execute("select count(*) from runs").fetchone()[0] == 2


def test_ros_config_and_bad_benchmarks_are_one_line(tmp_path, capsys):
    cfg = tmp_path / "tamp.xml"
    cfg.write_text("<Config><Problemfiles/></Config>")
    assert main(["benchmark", str(cfg), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "ROS <Config>" in err[0]
    bad = _bench(tmp_path, [(tmp_path / "missing.xml", "x")])
    assert main(["benchmark", str(bad), "--out", str(tmp_path / "o")]) == 2
    assert "file not found" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()  # nothing written


def test_taskfile_and_ros_config_given_to_solve_say_what_they_are(tmp_path, capsys):
    # Kautham's demo folders keep taskfiles (<Task>) and ROS configs (<Config>) beside their problems
    task, cfg = tmp_path / "taskfile_kthconfig.xml", tmp_path / "kthconfig.xml"
    task.write_text('<?xml version="1.0"?>\n<Task name="p.xml"><Transit><Conf> 0 0 </Conf></Transit></Task>')
    cfg.write_text("<Config><Problemfiles/></Config>")
    for f, what in ((task, "a Kautham taskfile"), (cfg, "ROS <Config>")):
        assert main(["solve", str(f), "--out", str(tmp_path / "p.json")]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and what in err[0] and "Traceback" not in err[0]
    assert not (tmp_path / "p.json").exists()
