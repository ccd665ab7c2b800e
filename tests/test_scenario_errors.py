"""ScenarioError: one line naming source, line and key, intact across processes."""

from safewalk.scenario.errors import ScenarioError, display_key
from scenario_files import BASE, error_of, write


def test_error_survives_pickling(tmp_path):
    import pickle

    err = error_of(write(tmp_path, BASE + "duraton = 3.0\n"))
    back = pickle.loads(pickle.dumps(err))
    assert (str(back), back.key, back.line, back.source) == (str(err), err.key, 5, err.source)


def test_message_reads_source_line_key_then_what_is_wrong():
    err = ScenarioError("expected a number", source="s.toml", line=7, path=("goal", 1))
    assert str(err) == "s.toml:7: goal[1]: expected a number"
    assert str(ScenarioError("no line", source="--set")) == "--set: no line"


def test_display_key_names_array_items_that_have_a_name():
    raw = {"obstacles": [{"name": "heavy"}, {"size": 1}], "pushes": [{}]}
    assert display_key(("obstacles", 0, "size"), raw) == "obstacles[heavy].size"
    assert display_key(("obstacles", 1, "size"), raw) == "obstacles[1].size"
    assert display_key(("obstacles", 5), raw) == "obstacles[5]"
    assert display_key(("controller", "hlip", "t_ssp"), None) == "controller.hlip.t_ssp"
