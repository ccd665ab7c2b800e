"""The behaviour stage: behaviour ticks at their rate, commands held between, interaction
sensing at every tick of a kick; with stand-ins, and closed loop on flat ground."""

from types import SimpleNamespace

import numpy as np
import pytest

from safewalk.behaviour.command import REST
from safewalk.control.behaviour_stage import BehaviourStage
from safewalk.runner import Episode
from safewalk.scenario import load_scenario


class _Behaviour:
    """Counts its calls; probes (measuring a box) for the first ``probe_calls`` of them."""

    def __init__(self, probe_calls=0):
        self.calls, self.probe_calls = [], probe_calls

    @property
    def probing(self):
        return len(self.calls) < self.probe_calls

    def command(self, t, pelvis, step_count, perceive, forward_cap):
        self.calls.append(t)
        boxes = perceive()
        probe = SimpleNamespace(measured_box=0) if self.probing else None
        return REST._replace(velocity=np.array([0.1, 0.0]), probe=probe, boxes=boxes)


class _Interaction:
    def __init__(self):
        self.updates = []

    def update(self, stance, boxes, measured_box, pd_torque, swing_error):
        self.updates.append((boxes, measured_box, pd_torque.copy()))


def _stage(behaviour, interaction=None, every=2):
    robot = SimpleNamespace(time=0.0, pelvis_xy=np.zeros(2), com=np.zeros(3),
                            leg_motors=lambda leg: slice(5 * leg, 5 * leg + 5))
    seen = []

    def perceive():
        seen.append(robot.time)
        return SimpleNamespace(positions=np.zeros((1, 3)))

    return BehaviourStage(robot, behaviour, interaction, None, perceive, every), robot, seen


STATE = SimpleNamespace(step_count=0, stance=0, swing=1)
TARGETS = SimpleNamespace(tau_ff=np.ones(10), swing_error=0.01)


def test_a_behaviour_tick_every_few_ticks_and_its_command_held_between():
    behaviour = _Behaviour()
    stage, robot, seen = _stage(behaviour, every=3)
    commands = []
    for tick in range(1, 10):
        robot.time = 0.002 * tick
        commands.append(stage.update(tick, STATE, TARGETS, np.zeros(10)))
    assert behaviour.calls == pytest.approx([0.002, 0.008, 0.014])
    assert seen == behaviour.calls  # perceived only at behaviour ticks
    assert commands[0] is commands[1] is commands[2] and commands[3] is not commands[2]
    # After a pause (standing: no walking ticks) the next walking tick is a behaviour tick.
    robot.time = 0.1
    stage.update(50, STATE, TARGETS, np.zeros(10))
    assert behaviour.calls[-1] == 0.1


def test_while_a_box_is_measured_sensing_runs_every_tick_on_its_own_percept():
    behaviour, interaction = _Behaviour(probe_calls=10), _Interaction()
    stage, robot, seen = _stage(behaviour, interaction, every=2)
    tau = np.arange(10.0)
    for tick in range(1, 9):
        robot.time = 0.002 * tick
        stage.update(tick, STATE, TARGETS, tau)
    assert len(behaviour.calls) == 4 and len(interaction.updates) == 8 and len(seen) == 8
    _, measured, pd_torque = interaction.updates[0]
    assert measured == 0 and np.array_equal(pd_torque, tau[5:] - 1.0)  # the swing leg's PD


def test_every_must_be_at_least_one():
    with pytest.raises(ValueError, match="every"):
        _stage(_Behaviour(), every=0)


@pytest.mark.parametrize("behaviour_hz", [250.0, 500.0])
def test_the_behaviour_runs_at_its_rate_and_its_command_is_held_between(behaviour_hz):
    episode = Episode(load_scenario("flat", ["duration_s=3.0",
                                             f"controller.rates.behaviour_hz={behaviour_hz}"]),
                      "baseline")
    controller = episode.controller
    behaviour = controller.behaviour
    calls, ticks = [], []
    command = behaviour.command

    def counted(t, *args, **kwargs):
        calls.append(t)
        return command(t, *args, **kwargs)

    behaviour.command = counted
    episode.on_step = lambda data: ticks.append(
        (controller.record.t, controller.record.command, controller.record.gait.mode))
    summary = episode.run()
    assert summary["status"] == "timeout"
    assert summary["rates_hz"] == {"pd": 2000.0, "planner": 500.0, "behaviour": behaviour_hz,
                                   "safety": None}
    walking = [(t, c) for t, c, mode in ticks if mode == "walk"]
    assert len(walking) > 500
    every = round(controller.control_dt ** -1 / behaviour_hz)
    assert np.allclose(np.diff(calls), every * controller.control_dt)
    # The shift's last tick already records the walk; the next is the first walking tick, and
    # a behaviour tick.
    assert calls[0] == walking[1][0]
    # Between behaviour ticks the record carries the same command object.
    fresh = [t for (t, c), (_, before) in zip(walking[1:], walking, strict=False)
             if c is not before]
    assert np.allclose(fresh, calls[:len(fresh)]) and len(fresh) >= len(calls) - 1
