"""The stage profiler on a real episode: every stage it names is reached through its wrapper."""

from dataclasses import replace

from safewalk.runner import Episode
from safewalk.runner.profile import LOOP, STAGES, profile_episode, stage_table
from safewalk.scenario import load_scenario


def test_every_stage_of_a_probing_episode_is_timed_and_the_stages_sum_to_the_run():
    scenario = load_scenario("paper")
    episode = Episode(replace(scenario, duration_s=2.0), "cbf-dob")
    summary, profiler = profile_episode(episode)
    # The safety planner only runs after probing, the estimator's finish after a kick.
    expected = {stage for stage, _, _ in STAGES} - {"safety planner"}
    assert expected <= set(profiler.calls), expected - set(profiler.calls)
    # Perception is called by the behaviour stage, through the profiler's wrapper: at least at
    # each 250 Hz behaviour tick from the end of the 0.6 s shift.
    assert profiler.calls["perception"] >= 0.9 * (2.0 - 0.6) * 250
    ticks = round(summary["sim_time_s"] / episode.model.opt.timestep)
    table = stage_table(profiler, ticks)
    assert abs(sum(share for _, _, share in table) - 1.0) < 1e-12
    assert LOOP in {stage for stage, _, _ in table}
