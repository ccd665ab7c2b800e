"""The sweep report: Wilson intervals, a pure function of the records, falls by cause."""

import json
import random

import pytest
from scipy.stats import binomtest

from safewalk.experiments.sweep import EPISODES_FILE, summarize, wilson_interval, write_report


def test_wilson_interval_known_values():
    assert wilson_interval(0, 10) == pytest.approx((0.0, 0.27753), abs=1e-5)
    assert wilson_interval(5, 10) == pytest.approx((0.23659, 0.76341), abs=1e-5)
    assert wilson_interval(10, 10) == pytest.approx((0.72247, 1.0), abs=1e-5)
    for k, n in [(1, 3), (7, 9), (81, 263), (0, 1), (40, 40)]:
        ci = binomtest(k, n).proportion_ci(confidence_level=0.95, method="wilson")
        assert wilson_interval(k, n) == pytest.approx((ci.low, ci.high), abs=1e-9)
    for k, n in [(3, 2), (-1, 2), (0, 0)]:
        with pytest.raises(ValueError):
            wilson_interval(k, n)


def record(episode, method, *, reached, fell=False, h_heavy=1.0, priority=(), t=None, ratio=2.0,
           mu=0.4, wall=1.0):
    return {"episode": episode, "method": method, "reached_goal": reached, "fell": fell,
            "status": "reached" if reached else "fell" if fell else "timeout",
            "min_h": {"heavy": h_heavy, "light": 0.5}, "priority": list(priority),
            "time_to_goal_s": t, "wall_time_s": wall, "real_time_factor": 1 / wall,
            "params": {"heavier": "heavy", "mass_ratio": ratio, "mean_friction": mu}}


def test_summarize_is_a_pure_function_of_the_records():
    records = []
    for i in range(20):
        records.append(record(i, "baseline", reached=i % 4 == 0, fell=i % 4 == 1,
                              h_heavy=-0.1 if i % 5 == 0 else 0.2, t=10.0 + i if i % 4 == 0
                              else None, ratio=1.5 + i, mu=0.3 + 0.01 * i))
        records.append(record(i, "cbf", reached=i % 2 == 0, t=12.0 if i % 2 == 0 else None,
                              priority=("heavy", "light") if i % 3 else ("light", "heavy"),
                              ratio=1.5 + i, mu=0.3 + 0.01 * i))
    report = summarize(records)
    shuffled = [dict(r, wall_time_s=random.Random(i).random()) for i, r in enumerate(records)]
    random.Random(0).shuffle(shuffled)
    assert summarize(shuffled) == report
    base, cbf = report["methods"]["baseline"], report["methods"]["cbf"]
    assert base["episodes"] == 20 and base["success"]["count"] == 5
    assert base["success"]["ci95"] == list(wilson_interval(5, 20))
    assert base["fall"]["count"] == 5 and base["primary_cbf_violation"]["count"] == 4
    assert base["mass_order_accuracy"] is None  # baseline has no priority list
    assert base["median_time_to_goal_s"] == 18.0
    assert cbf["mass_order_accuracy"]["count"] == 13 and cbf["mass_order_accuracy"]["n"] == 20
    assert cbf["statuses"] == {"reached": 10, "timeout": 10}
    bins = report["bins"]["mass_ratio"]
    assert len(bins["edges"]) == 3  # 20 episodes: two equal-count bins
    assert [b["n"] for b in bins["methods"]["cbf"]] == [10, 10]


def pushed_record(episode, *, light_kg, mu, reached, fell, touched_heavy=False):
    r = record(episode, "cbf", reached=reached, fell=fell)
    r["params"]["obstacles"] = {"heavy": {"mass_kg": 30.0, "friction": 0.5},
                                "light": {"mass_kg": light_kg, "friction": mu}}
    r["contacts"] = ([{"box": "heavy", "phase": "navigation"}] if touched_heavy else
                     [{"box": "heavy", "phase": "probing"}])
    return r


def test_slide_force_bins_pushable_subset_and_heavier_contact():
    from safewalk.experiments.sweep.report import PUSHABLE_FORCE_N, lighter_slide_force

    records = [pushed_record(i, light_kg=2.0 + i, mu=0.5, reached=i < 10, fell=i >= 15,
                             touched_heavy=i == 19) for i in range(20)]
    assert lighter_slide_force(records[3]["params"]) == pytest.approx(0.5 * 5.0 * 9.81)
    report = summarize(records)
    cbf = report["methods"]["cbf"]
    # μ m g ≤ 60 N ⇔ m ≤ 12.23 kg ⇔ episodes 0..10.
    pushable = cbf["pushable"]
    assert pushable["max_slide_force_n"] == PUSHABLE_FORCE_N
    assert (pushable["success"]["count"], pushable["success"]["n"]) == (10, 11)
    assert pushable["fall"]["count"] == 0
    assert cbf["heavier_touched_after_probing"]["count"] == 1
    falls = report["fall_bins"]["lighter_slide_force_n"]["methods"]["cbf"]
    assert [b["count"] for b in falls] == [0, 5]
    assert len(report["bins"]["lighter_slide_force_n"]["edges"]) == 3


def test_hard_barriers_are_the_heavier_box_the_walls_and_the_boxes_held_hard():
    safe = pushed_record(0, light_kg=5.0, mu=0.5, reached=True, fell=False)
    wall_hit = pushed_record(1, light_kg=5.0, mu=0.5, reached=True, fell=False)
    wall_hit["min_h"]["left"] = -0.01  # a wall: a min_h name that is not a box
    held_hit = pushed_record(2, light_kg=15.0, mu=0.5, reached=False, fell=False)
    held_hit["min_h"]["light"] = -0.02
    held_hit["push_decisions"] = {"light": {"push": False}, "heavy": {"push": False}}
    pushed = pushed_record(3, light_kg=5.0, mu=0.5, reached=True, fell=False)
    pushed["min_h"]["light"] = -0.3  # pushed on purpose: not a hard barrier
    pushed["push_decisions"] = {"light": {"push": True}, "heavy": {"push": False}}
    stats = summarize([safe, wall_hit, held_hit, pushed])["methods"]["cbf"]
    assert stats["hard_barrier_violation"]["count"] == 2
    assert stats["hard_barrier_violation"]["n"] == 4
    assert stats["primary_cbf_violation"]["count"] == 0


def test_the_heavier_box_lag_is_compared_with_each_records_own_tracking_margin():
    # r = 0.2 m; reach d = 0.25 m; e = 0.05 m in the first records, 0.1 m in the last.
    def lagged(episode, lag, e):
        r = record(episode, "cbf", reached=True)
        r["max_tracking_lag_m"] = {"heavy": lag, "light": 0.3}
        r["barrier_margins_m2"] = {"heavy": {"radius_m": 0.2,
                                             "zeta_planner": (0.45 + e) ** 2 - 0.04,
                                             "zeta_robot": 0.45 ** 2 - 0.04}}
        return r

    no_sample = record(4, "cbf", reached=True)  # never rode the heavier box's barrier
    records = [lagged(0, 0.04, 0.05), lagged(1, 0.06, 0.05), lagged(2, 0.08, 0.1),
               lagged(3, 0.12, 0.1), no_sample]
    stats = summarize(records)["methods"]["cbf"]["heavier_lag_beyond_margin"]
    assert (stats["count"], stats["n"]) == (2, 4)


def test_yaw_error_while_pushing_is_averaged_over_the_episodes_that_pushed_and_stood():
    from scipy.stats import t as student_t

    records = []
    for i, yaw in enumerate([0.10, 0.20, 0.30, 0.40]):
        r = record(i, "cbf-dob", reached=True)
        r["yaw_error_pushing"] = {"max_rad": yaw, "rms_rad": yaw / 2}
        records.append(r)
    fallen = record(4, "cbf-dob", reached=False, fell=True)
    fallen["yaw_error_pushing"] = {"max_rad": 3.0, "rms_rad": 1.0}  # the fall, not the push
    untouched = record(5, "cbf-dob", reached=True)
    untouched["yaw_error_pushing"] = None
    yaw = summarize([*records, fallen, untouched])["methods"]["cbf-dob"]["yaw_error_pushing"]
    assert yaw["max_rad"]["n"] == 4 and yaw["max_rad"]["mean"] == pytest.approx(0.25)
    half = student_t.ppf(0.975, 3) * 0.1290994449 / 2.0  # s = std([.1, .2, .3, .4], ddof=1)
    assert yaw["max_rad"]["ci95"] == pytest.approx([0.25 - half, 0.25 + half])
    assert yaw["rms_rad"]["mean"] == pytest.approx(0.125)
    alone = summarize([untouched])["methods"]["cbf-dob"]["yaw_error_pushing"]
    assert alone == {"max_rad": None, "rms_rad": None}


def test_falls_are_counted_by_their_cause_from_the_contact_truth(tmp_path):
    def fallen(episode, cause):
        return dict(record(episode, "cbf", reached=False, fell=True), fall_cause=cause)

    records = [
        fallen(0, {"phase": "probing", "boxes": {"heavy": 30.0}, "struck_by": "foot"}),
        fallen(1, {"phase": "navigation", "boxes": {"heavy": 9.0, "light": 5.0},
                   "struck_by": "leg"}),
        fallen(2, {"phase": "navigation", "boxes": {"light": 5.0}, "struck_by": "leg"}),
        fallen(3, {"phase": "navigation", "boxes": {}, "struck_by": None}),
        record(4, "cbf", reached=False, fell=True),  # an older record: no fall_cause
        record(5, "cbf", reached=True),
    ]
    (tmp_path / EPISODES_FILE).write_text("".join(json.dumps(r) + "\n" for r in records))
    report = write_report(tmp_path)
    assert report["methods"]["cbf"]["fall_causes"] == {
        "probing": 1, "heavier_box": 1, "other_box": 1, "no_contact": 1, "unclassified": 1,
        "leg_struck": 2}
    assert "| cbf | 5 | 1 | 1 | 1 | 1 | 1 | 2 |" in (tmp_path / "report.md").read_text()
