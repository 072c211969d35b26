"""Bad input on the command line: one line naming the input and what is allowed, exit 2, nothing
half-written (issue: hardening)."""

from __future__ import annotations

import json
import math

import pytest

from twin.app.cli import main


def _csv(path, text: str | bytes):
    if isinstance(text, bytes):
        path.write_bytes(text)
    else:
        path.write_text(text)
    return path


@pytest.mark.parametrize(
    ("argv", "words"),
    [
        (["run", "step", "--seed", "-5", "--no-render"], "--seed -5"),
        (["run", "step", "--seed", str(10**23), "--no-render"], "--seed"),
        (["run", "step", "--duration", "1e9", "--no-render"], "--duration"),
        (["run", "step", "--duration", "nan", "--no-render"], "--duration"),
        (["run", "step", "--current", "0.3", "--no-render"], "step does not use --current"),
        (["run", "pulse-fast", "--theta", "30"], "pulse-fast does not use --theta"),
        (["run", "pulse-fast", "--controller", "pid"], "does not use --controller"),
        (["run", "open-loop", "--input", "IN", "--sensor", "truth"], "does not use --sensor"),
        (["bench", "--only", "nosuch"], "no such benchmark"),
        (["model", "check", "--seconds", "nan"], "--seconds nan"),
        (["model", "check", "--seconds", "-1"], "--seconds -1"),
        (["calibrate", "--from-model", "--board-images", "DIR", "--out", "c.json"], "not both"),
        (["calibrate", "--from-model", "--out", "/proc/no/such/dir/c.json"], "cannot write"),
    ],
)
def test_bad_command_line_values_exit_2_with_one_line(tmp_path, capsys, argv, words):
    duty = _csv(tmp_path / "in.csv", "t_s,xz+,xz-,yz+,yz-\n0,0.1,0,0,0\n1,0,0,0,0\n")
    argv = [str(duty) if a == "IN" else str(tmp_path) if a == "DIR" else a for a in argv]
    out = tmp_path / "run"
    if argv[0] == "run":
        argv += ["--out", str(out)]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and words in err[0], err
    assert not out.exists()


@pytest.mark.parametrize(
    ("scenario", "flag", "content", "words"),
    [
        ("open-loop", "--input", b"\xff\xfe\x00binary", "not a UTF-8 text file"),
        ("waypoints", "--file", b"\x89PNG\r\n\x1a\n\x00", "not a UTF-8 text file"),
        ("open-loop", "--input", "t_s,xz+,xz-,yz+,yz-\n-1,0,0,0,0\n1,0,0,0,0\n", "negative"),
        (
            "open-loop",
            "--input",
            "t_s,xz+,xz-,yz+,yz-\n2,0.5,0,0,0\n5,0,0,0,0\n",
            "starts at t = 0",
        ),
    ],
)
def test_bad_table_files_exit_2(tmp_path, capsys, scenario, flag, content, words):
    path = _csv(tmp_path / "t.csv", content)
    out = tmp_path / "run"
    assert main(["run", scenario, flag, str(path), "--no-render", "--out", str(out)]) == 2
    assert words in capsys.readouterr().err and not out.exists()


def test_a_binary_parameter_file_exits_2(tmp_path, capsys):
    bad = _csv(tmp_path / "p.toml", b"\x00\xff\xfe")
    assert main(["run", "arc", "--params", str(bad), "--out", str(tmp_path / "r")]) == 2
    assert "not a UTF-8 text file" in capsys.readouterr().err


def test_model_check_of_a_scene_that_is_not_a_catheter_says_so(tmp_path, capsys):
    scene = tmp_path / "ball.xml"
    scene.write_text("<mujoco><worldbody><geom type='sphere' size='0.1'/></worldbody></mujoco>")
    assert main(["model", "check", str(scene), "--json"]) == 1
    report = json.loads(capsys.readouterr().out)
    assert any("not a catheter scene" in w and "xz+" in w for w in report["warnings"])


def test_run_json_on_stdout_is_valid_json_even_with_nan(tmp_path, capsys):
    # 2 s of a step never settles: its settling time is NaN in the summary
    assert (
        main(
            [
                "run",
                "step",
                "--no-render",
                "--duration",
                "2",
                "--json",
                "--out",
                str(tmp_path / "r"),
            ]
        )
        == 0
    )
    text = capsys.readouterr().out
    assert "NaN" not in text
    summary = json.loads(text)
    assert summary["settling_time_s"] is None or math.isfinite(summary["settling_time_s"])


def test_waypoint_phi_takes_the_short_way_round(tmp_path):
    from twin.run.scenarios import make_scenario

    path = _csv(tmp_path / "w.csv", "t_s,theta_deg,phi_deg\n0,30,170\n10,30,-170\n")
    sc = make_scenario("waypoints", waypoints_path=path)
    mid_phi = math.degrees(sc.reference_at(5.0)[1])
    assert abs(abs(mid_phi) - 180.0) < 1e-6  # through 180, not through 0
