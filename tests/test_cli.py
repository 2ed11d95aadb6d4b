import json
import subprocess
import sys

from mjxplan.cli import main


def test_scenes_lists_every_family(capsys):
    assert main(["scenes", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert {"cleaning_robot", "s2d", "c3d", "rigid2d"} <= set(out)
    assert out["cleaning_robot"]["seats_max"]["default"] == 10


def test_render_writes_png(tmp_path):
    out = tmp_path / "s.png"
    assert main(["render", "s2d", "--seed", "3", "--out", str(out)]) == 0
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    out3 = tmp_path / "c.png"
    assert main(["render", "c3d", "--out", str(out3), "boxes=3"]) == 0
    assert out3.stat().st_size > 1000


def test_bad_input_is_one_line_and_exit_2(tmp_path, capsys):
    out = ["--out", str(tmp_path / "x.png")]
    # one case as a user meets it, in a process of its own; the others in this one (an exception escaping
    # main would fail the test as surely as a traceback on stderr)
    r = subprocess.run([sys.executable, "-m", "mjxplan.cli", "render", "no_such_family", *out],
                       capture_output=True, text=True)
    assert r.returncode == 2 and "Traceback" not in r.stderr, r.stderr
    assert len([ln for ln in r.stderr.splitlines() if ln.startswith("mjxplan")]) == 1, r.stderr
    for args in (["render", "s2d", "blocks=99"], ["render", "s2d", "colour=3"], ["render", str(tmp_path / "missing.xml")]):
        assert main([*args, *out]) == 2, args
        err = capsys.readouterr().err
        assert len([ln for ln in err.splitlines() if ln.startswith("mjxplan")]) == 1 and "Traceback" not in err, err
    assert not (tmp_path / "x.png").exists()


def test_help_for_each_command():
    for cmd in ("scenes", "render", "quickstart"):
        r = subprocess.run([sys.executable, "-m", "mjxplan.cli", cmd, "--help"], capture_output=True, text=True)
        assert r.returncode == 0 and "usage: mjxplan " + cmd in r.stdout
