"""``robopercept shop``: the grocery-shopper robot closed loop in the simulated store, across
seeds and planners, through the CLI, and on bad input."""

from __future__ import annotations

import json
from importlib import resources

import numpy as np
import pytest

from robopercept.cli.main import main
from robopercept.errors import InvalidInputError
from robopercept.pipelines.shop import product_names, run_shop
from robopercept.sim.world import load_scenario


@pytest.mark.parametrize("seed", range(10))
def test_default_list_every_seed_collects_and_never_collides(tmp_path, seed):
    run = run_shop(out=tmp_path / "shop", seed=seed)
    m = run.metrics
    # measured at seeds 0-9: 11 of 11 every seed, ATE 0.027-0.031 m, reach error <= 0.036 m
    assert m["items_requested"] == 11
    assert m["items_collected"] >= 10  # >= 9/10 per run
    assert m["base_collisions"] == 0 and m["arm_collisions"] == 0
    assert m["min_clearance_m"] > 0
    assert m["localization_ate_m"] < 0.05 and m["localization_max_m"] < 0.15
    assert m["arm_reach_error_max_m"] <= 0.05
    # the grasp point comes from the shelf camera, in the robot's frame: MCL's error drops out
    assert m["vision_error_max_m"] < 0.01 and m["arm_reach_error_max_m"] < 0.01
    assert "RGB-D shelf camera" in run.meta["tiers"]["vision"]
    # smoothed any-angle paths: never longer than 8-connected A* by more than a few %
    assert 0.9 < m["planned_over_optimal"] < 1.05
    # the truth and estimate really differ (the robot localizes, it is not told its pose)
    res = run.result
    err = np.hypot(*(res.estimate[:, :2] - res.truth[:, :2]).T)
    assert 0.005 < float(np.median(err)) < 0.05


@pytest.mark.parametrize(
    ("planner", "seed"), [("rrt-connect", 0), ("rrt-connect", 1), ("rrtstar", 0)]
)
def test_sampling_planners_drive_the_same_tour(tmp_path, planner, seed):
    m = run_shop(out=tmp_path / "shop", seed=seed, planner=planner).metrics
    assert m["items_collected"] >= 10
    assert m["base_collisions"] == 0 and m["arm_collisions"] == 0
    assert m["planned_over_optimal"] < 1.15


@pytest.mark.parametrize("seed", [0, 1])
def test_the_darkest_lighting_level_through_the_cli(tmp_path, seed):
    out = tmp_path / "dark"
    args = ["shop", "--lighting", "0.2", "--seed", str(seed), "--out", str(out), "--quiet"]
    assert main(args) == 0
    m = json.loads((out / "metrics.json").read_text())
    assert m["items_collected"] >= 10 and m["base_collisions"] == 0 and m["arm_collisions"] == 0
    assert m["vision_error_max_m"] < 0.01 and m["meta"]["lighting"] == 0.2


def test_map_mode_carries_the_localization_error_into_the_arm(tmp_path):
    m = run_shop(out=tmp_path / "map", seed=0, vision="map").metrics
    assert m["items_collected"] >= 10 and m["arm_collisions"] == 0
    assert np.isnan(m["vision_error_max_m"])
    # the map's grasp point seen from the MCL estimate: its error is the localization error
    assert 0.01 < m["arm_reach_error_max_m"] <= 0.05


def test_a_wrong_or_missing_camera_detection_is_a_status_not_a_grasp(tmp_path, monkeypatch):
    from robopercept.pipelines import shop

    def far(self, true_pose, est_pose, box, rng):
        return np.r_[box.center + np.array([0.3, 0.0]), 0.3], ""

    monkeypatch.setattr(shop._ShelfCamera, "locate", far)
    run = run_shop(out=tmp_path / "a", items=["red", "green"])
    for o in run.result.items:
        assert o.status.startswith("vision: the") and "from where the map puts it" in o.status
        assert not o.collected and o.arm_motion_s == 0.0
    assert run.metrics["arm_collisions"] == 0
    monkeypatch.setattr(
        shop._ShelfCamera, "locate", lambda *a: (None, "no red product in the shelf camera's view")
    )
    run = run_shop(out=tmp_path / "b", items=["red"])
    assert run.result.items[0].status == "vision: no red product in the shelf camera's view"


def test_exploring_the_store_first_maps_it_then_shops(tmp_path):
    from robopercept.mapping.occupancy import load_map_server

    out = tmp_path / "ex"
    assert main(["shop", "--mapping", "explore", "--out", str(out), "--quiet"]) == 0
    m = json.loads((out / "metrics.json").read_text())
    # measured (seed 0): 11/11, coverage 1.000, occupied F1 0.998, explored in 150-200 sim s
    assert m["items_collected"] >= 10 and m["base_collisions"] == 0 and m["arm_collisions"] == 0
    assert m["map_coverage"] > 0.97 and m["map_occupied_f1"] > 0.9
    assert m["explore_s"] < 600 and m["localization_ate_m"] < 0.05
    assert m["meta"]["mapping"] == "explore" and "frontier" in m["meta"]["tiers"]["mapping"]
    grid = load_map_server(out / "map.yaml")
    assert grid.shape == (220, 260)  # the store's 12 x 10 m plus 0.5 m around, at 5 cm


def test_shop_cli_as_a_user_runs_it(tmp_path):
    out = tmp_path / "run"
    assert (
        main(
            [
                "shop",
                "--list",
                "red,blue-2",
                "--planner",
                "rrt-connect",
                "--out",
                str(out),
                "--quiet",
            ]
        )
        == 0
    )
    m = json.loads((out / "metrics.json").read_text())
    assert m["items_requested"] == 2 and m["items_collected"] == 2
    assert m["meta"]["items"] == ["red", "blue-2"] and "manipulation" in m["meta"]["tiers"]
    for f in (
        "report.html",
        "trajectory.tum",
        "groundtruth.tum",
        "items.csv",
        "shop.png",
        "frames.png",
    ):
        assert (out / f).stat().st_size > 0, f
    rows = (out / "items.csv").read_text().splitlines()
    assert rows[0].startswith("name,status") and len(rows) == 3 and ',"collected",1,' in rows[1]
    arm = np.genfromtxt(
        out / "arm_motions.csv", delimiter=",", skip_header=1, dtype=None, encoding="utf-8"
    )
    names = {r[0] for r in arm}
    assert names == {"red", "blue-2"}
    for name in names:  # 20 Hz, from rest at t = 0, increasing, within the joint limits
        q = np.array([list(r)[2:] for r in arm if r[0] == name], float)
        t = np.array([r[1] for r in arm if r[0] == name], float)
        assert t[0] == 0.0 and np.all(np.diff(t) >= 0) and 5.0 < t[-1] < 60.0
        assert np.all(np.abs(q) < 3.1)
    assert "Grocery shopper" in (out / "report.html").read_text()


def test_unknown_item_and_bad_start_are_clear_errors(tmp_path, capsys):
    assert main(["shop", "--list", "red,caviar", "--out", str(tmp_path / "a"), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "caviar" in err and "red-2" in err  # names the bad item and what the store sells
    with pytest.raises(InvalidInputError, match="start"):
        run_shop(out=tmp_path / "b", start=(6.0, 2.0, 0.0))  # inside a shelf
    with pytest.raises(InvalidInputError, match="planner"):
        run_shop(out=tmp_path / "c", planner="teleport")
    with pytest.raises(InvalidInputError, match="mapping"):
        run_shop(out=tmp_path / "g", mapping="slam")
    with pytest.raises(InvalidInputError, match="vision"):
        run_shop(out=tmp_path / "d", vision="lidar")
    with pytest.raises(InvalidInputError, match="lighting"):
        run_shop(out=tmp_path / "e", lighting=float("nan"))
    assert main(["shop", "--lighting", "0", "--out", str(tmp_path / "f"), "--quiet"]) == 2


def test_an_unreachable_shelf_is_a_status_and_the_rest_is_collected(tmp_path):
    text = resources.files("robopercept.sim.scenarios").joinpath("store.yaml").read_text()
    # fence in the first red product's aisle spot: no path reaches its approach pose
    text = text.replace(
        "walls:\n",
        "walls:\n  - {points: [[2.3, 2.62], [3.7, 2.62], [3.7, 3.5], [2.3, 3.5], [2.3, 2.62]], color: [200, 200, 200]}\n",
        1,
    )
    head, _, _ = text.partition("  waypoints:")
    text = (
        head + "  waypoints:\n    - [11.0, 1.0]\n    - [1.0, 1.0]\n"
    )  # the scripted tour would cross it
    world = tmp_path / "fenced.yaml"
    world.write_text(text)
    assert product_names(load_scenario("store"))[0] == "red"
    run = run_shop(world, out=tmp_path / "shop", items=["red", "green", "orange"])
    by_name = {o.name: o for o in run.result.items}
    assert by_name["red"].status.startswith("unreachable") and not by_name["red"].collected
    assert by_name["green"].collected and by_name["orange"].collected
    assert run.metrics["items_collected"] == 2 and run.metrics["base_collisions"] == 0


def test_a_users_broken_or_missing_world_file_is_one_line_exit_2(tmp_path, capsys):
    bad = tmp_path / "my_store.yaml"
    bad.write_text("name: mine\nboxes:\n  - {center: [1, 2], size: oops}\n")
    assert main(["shop", str(bad), "--out", str(tmp_path / "a"), "--quiet"]) == 2
    assert "my_store.yaml" in capsys.readouterr().err
    assert main(["shop", str(tmp_path / "nope.yaml"), "--out", str(tmp_path / "b"), "--quiet"]) == 2
    assert "nope.yaml" in capsys.readouterr().err
    assert not (tmp_path / "a").exists() and not (tmp_path / "b").exists()
