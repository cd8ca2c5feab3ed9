"""The ``fjoin`` command end to end, with tiny counts: one JSON object on stdout each."""

import csv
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
    with (tmp_path / "episodes.csv").open() as handle:
        rows = list(csv.DictReader(handle))
    assert [int(r["seed"]) for r in rows] == list(range(6))
    assert [r["formation"] for r in rows] == list(FORMATIONS)
    assert sum(r["success"] == "True" for r in rows) == 6 - len(failed)
    intruded = sum(int(r["ospace_intrusion_steps"]) > 0 for r in rows)
    assert intruded == round(6 * report["overall"]["ospace_intrusion_rate"])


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


def test_perceive_reads_a_pose_file_as_the_perceiver_does(tmp_path, capsys):
    import numpy as np

    from fjoin_env.env import JoinEnv
    from perception.detector import KeypointDetector
    from perception.ground import CameraMount
    from perception.perceiver import Perceiver
    from perception.pose_io import write_coco, write_tfjs
    from train.perceive import describe_estimate

    config = {"scene": {"outliers": [0, 0], "clutter": [0, 0], "formations": ["triangle"]}}
    env = JoinEnv(observation="ego", config=config)
    frame = env.reset(seed=1)[1]["ego_frame"]
    detections = KeypointDetector().detect(frame, np.random.default_rng(0))
    k = frame.intrinsics
    camera = ["--intrinsics", *(str(v) for v in (k.fx, k.fy, k.cx, k.cy)), "--pitch-deg", "6"]
    expected = describe_estimate(
        Perceiver(k, CameraMount.from_camera_config(env.config["camera"])).from_detections(
            detections
        )
    )
    assert expected["target"] is not None and len(expected["people"]) == 3
    write_tfjs(tmp_path / "poses.json", detections, flavour="movenet")
    report = run_json(capsys, ["perceive", str(tmp_path / "poses.json"), *camera, "--json"])
    assert report["format"] == "tfjs" and report["images"] == {"poses.json": expected}
    write_coco(tmp_path / "coco.json", {7: detections, 8: detections})
    argv = ["perceive", str(tmp_path / "coco.json"), *camera, "--image-id", "7", "--json"]
    report = run_json(capsys, argv)
    assert report["format"] == "coco" and report["images"] == {"7": expected}
    assert main(["perceive", str(tmp_path / "poses.json"), *camera]) == 0
    assert "* the group of interest" in capsys.readouterr().out
    # With the aligned depth image, as an RGB-D camera gives it.
    np.save(tmp_path / "depth.npy", frame.depth)
    mount = CameraMount.from_camera_config(env.config["camera"])
    with_depth = Perceiver(k, mount).from_detections(detections, frame.depth)
    argv = [
        "perceive",
        str(tmp_path / "poses.json"),
        *camera,
        "--depth",
        str(tmp_path / "depth.npy"),
    ]
    report = run_json(capsys, [*argv, "--json"])
    assert report["images"]["poses.json"] == describe_estimate(with_depth)
    assert {p["position_from"] for p in report["images"]["poses.json"]["people"]} == {"depth"}
    # A RealSense's millimetres, with their scale, give the same people.
    millimetres = np.round(frame.depth.astype(np.float64) * 1000).astype(np.uint16)
    np.save(tmp_path / "mm.npy", millimetres)
    argv_mm = [*argv[:-1], str(tmp_path / "mm.npy"), "--depth-scale", "0.001", "--json"]
    people_mm = run_json(capsys, argv_mm)["images"]["poses.json"]["people"]
    people = report["images"]["poses.json"]["people"]
    xy_mm = np.array([(p["x"], p["y"]) for p in people_mm])
    np.testing.assert_allclose(xy_mm, [(p["x"], p["y"]) for p in people], atol=0.01)
    np.save(tmp_path / "small.npy", frame.depth[:100])
    np.savez(tmp_path / "depth.npz", depth=frame.depth)
    np.save(tmp_path / "complex.npy", frame.depth.astype(np.complex64))
    np.save(tmp_path / "negative.npy", -frame.depth)
    for depth_args, message in (
        ([str(tmp_path / "small.npy")], "(100, 640) but the poses' image is 480 x 640"),
        ([str(tmp_path / "mm.npy")], "integer depth (uint16) needs --depth-scale"),
        ([str(tmp_path / "depth.npz")], "an .npz archive"),
        ([str(tmp_path / "complex.npy")], "expected numbers, got dtype complex64"),
        ([str(tmp_path / "negative.npy")], "negative or infinite depth"),
        ([str(tmp_path / "mm.npy"), "--depth-scale", "-1"], "--depth-scale must be > 0"),
    ):
        assert main([*argv[:-1], *depth_args]) == 2
        assert message in capsys.readouterr().err, depth_args
    for bad, message in (
        (["--target", "biggest"], "--target takes 'nearest' or X,Y"),
        (["--image-id", "7"], "--image-id is for COCO files"),
        (["--camera-height", "0"], "--camera-height must be a height > 0 m"),
        (["--hfov-deg", "200"], "--hfov-deg must be between 0 and 180"),
        (["--camera-height", "inf"], "--camera-height must be a height > 0 m"),
        (["--pitch-deg", "nan"], "--pitch-deg must be between -90 and 90"),
        (["--camera-forward", "nan"], "--camera-forward must be finite"),
        (["--intrinsics", "466", "466", "nan", "240"], "all finite"),
        (["--intrinsics", "466", "466", "-5000", "240"], "principal point (-5000, 240) lies"),
        (["--image-size", "320", "240"], "file says (640, 480) but image_size=(320, 240)"),
        (["--depth-scale", "0.001"], "--depth-scale is for --depth"),
    ):
        assert main(["perceive", str(tmp_path / "poses.json"), *bad]) == 2
        assert message in capsys.readouterr().err
    assert main(["perceive", str(tmp_path / "missing.json")]) == 2
    assert "missing.json: cannot read" in capsys.readouterr().err
    (tmp_path / "binary.json").write_bytes(b"\xff\xfe[]")
    assert main(["perceive", str(tmp_path / "binary.json")]) == 2
    assert "binary.json: not UTF-8 text" in capsys.readouterr().err
    bare = tmp_path / "bare.json"
    write_tfjs(bare, detections, wrap=False)
    assert main(["perceive", str(bare)]) == 2
    assert "the image size is unknown: give --image-size W H" in capsys.readouterr().err
    with pytest.raises(SystemExit):  # one camera model or the other
        main(["perceive", str(bare), "--hfov-deg", "60", "--intrinsics", "1", "1", "1", "1"])
    assert "not allowed with argument" in capsys.readouterr().err


def test_evaluate_reports_the_perception_it_ran_behind():
    from perception.wrapper import OPTIONS, resolved_options
    from train.evaluate import evaluate

    report, _, _ = evaluate("scripted", episodes=1, seed=0, show_progress=False)
    assert report["perception"] == resolved_options() and set(report["perception"]) == set(OPTIONS)
    assert report["perception"]["member_out_of_view_s"] is None
    oracle, _, _ = evaluate("oracle", episodes=1, seed=0, show_progress=False)
    assert "perception" not in oracle  # ground truth: no perception to run behind
