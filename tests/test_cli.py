"""The ``fjoin`` command end to end, with tiny counts: one JSON object on stdout each."""

import json

import pytest

from fjoin_env.formations import FORMATIONS
from train.cli import build_parser, main


def run_json(capsys, argv):
    assert main(argv) == 0
    out = capsys.readouterr().out.strip().splitlines()
    assert len(out) == 1, out  # exactly one JSON object, nothing else on stdout
    return json.loads(out[0])


def test_demo_writes_a_gif_and_prints_metrics(tmp_path, capsys):
    gif = tmp_path / "demo.gif"
    report = run_json(capsys, ["demo", "--json", "--ego", "--out", str(gif), "--max-steps", "40"])
    assert gif.stat().st_size > 1000 and (tmp_path / "demo_ego.png").exists()
    for key in (
        "success",
        "final_position_error",
        "heading_error_deg",
        "stopping_distance",
        "approach_angle_deg",
        "formation",
        "viewing_angle_bin",
    ):
        assert key in report
    assert report["steps"] <= 40


def test_demo_rejects_a_bad_scene_argument():
    with pytest.raises(SystemExit):
        main(["demo", "--scene", "nofile.json"])
    with pytest.raises(SystemExit):
        main(["demo", "--scene", "missing.json:3"])


def test_bad_input_ends_with_one_line_naming_it(tmp_path, capsys):
    assert main(["demo", "--formation", "hexagon"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1].startswith("fjoin demo: unknown formation 'hexagon'")
    assert "Traceback" not in "".join(err)
    not_a_policy = tmp_path / "p.json"
    not_a_policy.write_text("{not json")
    (tmp_path / "p.npz").write_bytes(b"")
    argv = ["evaluate", "--controller", "ppo", "--policy", str(not_a_policy), "--episodes", "1"]
    assert main(argv) == 2
    assert "not valid JSON" in capsys.readouterr().err
    with pytest.raises(SystemExit, match="ppo only"):
        main(["evaluate", "--controller", "scripted", "--policy", str(not_a_policy)])
    with pytest.raises(SystemExit, match="exclude each other"):
        main(["demo", "--scene", f"{not_a_policy}:0", "--formation", "circle"])
    with pytest.raises(SystemExit, match="folder"):
        main(["demo", "--scene", f"{tmp_path}:0"])
    for argv in (
        ["demo", "--max-steps", "0"],
        ["bench", "--frames", "-2"],
        ["bench", "--steps", "x"],
    ):
        with pytest.raises(SystemExit):
            build_parser().parse_args(argv)
    assert "must be at least 1" in capsys.readouterr().err


def test_bench_prints_every_figure(capsys):
    report = run_json(capsys, ["bench", "--json", "--steps", "300", "--frames", "10"])
    for key in (
        "env_oracle_steps_per_s",
        "env_oracle_10people_steps_per_s",
        "render_detect_fps",
        "env_ego_steps_per_s",
        "perception_ms_p50",
        "perception_ms_p99",
    ):
        assert report[key] > 0


def test_evaluate_reports_overall_and_per_formation(tmp_path, capsys):
    report = run_json(
        capsys,
        [
            "evaluate",
            "--controller",
            "oracle",
            "--episodes",
            "6",
            "--gif-episodes",
            "1",
            "--out",
            str(tmp_path),
            "--json",
        ],
    )
    for key in (
        "success_rate",
        "collision_rate",
        "ospace_intrusion_rate",
        "final_position_error_m_median",
        "heading_error_deg_median",
        "stopping_distance_error_m_median",
    ):
        assert key in report["overall"]
    assert len(report["per_formation"]) == 6
    assert report["overall"]["success_rate"] >= 5 / 6
    failed = report["failed_episodes"]
    assert len(failed) == round(6 * (1 - report["overall"]["success_rate"]))
    for episode in failed:
        assert episode["seed"] == episode["episode"] and episode["formation"] in FORMATIONS
    assert (tmp_path / "trajectories.png").exists() and (tmp_path / "episodes.gif").exists()


def test_unknown_subcommands_and_options_are_rejected(capsys):
    with pytest.raises(SystemExit):
        build_parser().parse_args(["fly"])
    with pytest.raises(SystemExit):
        build_parser().parse_args(["evaluate", "--controller", "telepathy"])
    capsys.readouterr()
    # An option the subcommand does not have is reported with that subcommand's usage.
    for argv, prog in (
        (["demo", "--bogus"], "fjoin demo"),
        (["train", "ppo", "-x"], "fjoin train ppo"),
    ):
        with pytest.raises(SystemExit):
            main(argv)
        err = capsys.readouterr().err
        assert err.startswith(f"usage: {prog} ") and f"{prog}: error: unrecognized" in err


def test_the_shield_is_a_ppo_option_only():
    with pytest.raises(SystemExit):
        build_parser().parse_args(["evaluate", "--controller", "ppo", "--shield", "maybe"])
    with pytest.raises(SystemExit, match="ppo only"):
        main(["evaluate", "--controller", "oracle", "--shield", "on", "--episodes", "1"])


def test_ppo_controller_runs_shielded_as_its_file_says_unless_told():
    from controllers.ppo import load_policy
    from train.evaluate import make_controller

    shipped = load_policy()
    assert make_controller("ppo").shield is shipped.header.get("shield", False)
    assert make_controller("ppo", shield=False).shield is False
    assert make_controller("ppo", shield=True).shield is True
