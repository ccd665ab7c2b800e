"""Building a walking controller for a scenario and a method: the one place stages are wired.

A method (``safewalk.methods``) says which layers to compose; the scenario gives their
parameters (``[controller]``), the start, the goal and the boxes. Only what a real robot could
know reaches the controller: the boxes' perceived pose, twist and size, their declared μ, and
the walls (static and declared known).
"""

from __future__ import annotations

import numpy as np

from safewalk.behaviour.command import Behaviour
from safewalk.behaviour.detour import Detour
from safewalk.behaviour.probe import ProbePlanner
from safewalk.control.contact import BoxContact
from safewalk.control.record import Composition
from safewalk.control.walking import WalkingController
from safewalk.estimation.interaction import InteractionSensing
from safewalk.estimation.online import OnlineEstimator
from safewalk.gait.footholds import FootholdGuard
from safewalk.gait.scheduler import GaitScheduler
from safewalk.gait.stepping import CorrectionGate, SteppingLaw
from safewalk.geometry import HeadingFrame
from safewalk.methods import MethodSpec
from safewalk.robots.servos import PdServos
from safewalk.safety.cbf import SegmentBarrier, footprint_radius
from safewalk.safety.planner import SafetyPlanner, wall_radius
from safewalk.safety.route import Keepouts
from safewalk.scenario import Scenario
from safewalk.wbc.whole_body import WholeBodyController
from safewalk.world.perception import BoxObserver, BoxPerception
from safewalk.world.scene import Scene


def build_controller(scene: Scene, scenario: Scenario, method: MethodSpec, seed: int = 0,
                     probing: bool | None = None) -> WalkingController:
    """The controller of ``method`` for ``scenario`` in ``scene``.

    Args:
        scene: The compiled scene of the scenario.
        scenario: The validated scenario.
        method: Which layers to compose.
        seed: Seed of the perception noise.
        probing: Whether to probe the boxes first; None: as the method says (or when
            ``controller.probe.enabled``). Never without boxes.

    Returns:
        The controller, not reset yet.

    Raises:
        ValueError: ``controller.rates.pd_hz`` is not the simulation rate.
    """
    cfg = scenario.controller
    sim_dt = scene.model.opt.timestep
    if abs(1.0 / sim_dt - cfg.rates.pd_hz) > 1e-6 * cfg.rates.pd_hz:
        raise ValueError("controller.rates.pd_hz must equal 1 / simulation timestep")
    robot = scene.biped()
    frame = HeadingFrame.from_yaw(scenario.start_yaw)
    obstacles = scenario.obstacles
    if probing is None:
        probing = cfg.probe.enabled or method.probes
    probing = probing and bool(obstacles)
    walls = scenario.walls
    use_safety = method.safety and bool(obstacles or walls)

    # The observers' correction only at the boxes needs the box-contact stage's footprints.
    gate = (CorrectionGate(cfg.dob.contact_reach)
            if method.dob and use_safety and cfg.footholds.enabled and cfg.dob.contact_reach > 0
            else None)
    stepping = SteppingLaw(cfg.hlip, cfg.dob if method.dob else None, gate)
    gait = GaitScheduler(stepping.model, cfg.hlip.step_width, cfg.hlip.z0, cfg.swing,
                         scene.floor_height, robot.foot_radius)
    wbc = WholeBodyController(robot, cfg.task, cfg.gains, frame, cfg.hlip.z0,
                              scene.floor_height)

    interaction = probe = None
    if probing:
        est = cfg.estimation
        estimator = OnlineEstimator(robot.mass, stepping.model.lam,
                                    [o.friction for o in obstacles], gamma=est.gamma,
                                    force_scale=est.force_scale)
        interaction = InteractionSensing(robot, estimator)
        probe = ProbePlanner(cfg.probe, frame, classify=interaction.finish_box)
    safety = None
    if use_safety:
        nav = cfg.navigation
        names = [o.name for o in obstacles]
        safety = SafetyPlanner(cfg.safety, [footprint_radius(o.size[:2]) for o in obstacles],
                               nav.speed_max, nav.kp,
                               velocity_box=(nav.backward_speed_max, nav.speed_max,
                                             nav.lateral_speed_max),
                               heading=scenario.start_yaw,
                               fixed_order=[names.index(name) for name in cfg.safety.priority],
                               walls=[SegmentBarrier(w.start, w.end,
                                                     wall_radius(w.thickness, cfg.safety))
                                      for w in walls])
    perception = None
    if probe is not None or safety is not None:
        observer = BoxObserver(scene.model, scene.box_bodies, scenario.perception,
                               np.random.default_rng([seed, 1]))
        perception = BoxPerception(observer, [o.size[:2] for o in obstacles],
                                   scenario.start_yaw)
    priority = (lambda: interaction.order) if interaction else None
    hard = None
    if interaction is not None:
        sensing, safety_cfg = interaction, cfg.safety

        def hard() -> list[int]:
            """Boxes whose slide force may be beyond the push capability, or is unknown."""
            return [i for i in range(len(obstacles))
                    if not sensing.push_decision(i, safety_cfg.push_capability_n,
                                                 safety_cfg.push_sigmas).push]

    detour = None
    if safety is not None and cfg.route.enabled:
        wall_keepouts = Keepouts(np.array([w.start for w in walls]).reshape(-1, 2),
                                 np.array([w.end for w in walls]).reshape(-1, 2),
                                 np.array([b.radius for b in safety.walls]))
        detour = Detour(cfg.route, np.asarray(scenario.goal), cfg.navigation.goal_tolerance,
                        safety.keepout_radii, wall_keepouts)
    behaviour = Behaviour(np.asarray(scenario.goal), frame, cfg.navigation, probe, cfg.probe,
                          safety, round(cfg.rates.behaviour_hz / cfg.safety.rate_hz),
                          len(obstacles), priority=priority, hard=hard, detour=detour,
                          goal_yaw=scenario.goal_yaw)
    box_contact = None
    if safety is not None and cfg.footholds.enabled:
        guard = FootholdGuard(cfg.footholds, scenario.start_yaw, robot.foot_half_length,
                              robot.foot_radius)
        planner = safety

        def barrier_order() -> tuple[int, ...]:
            """The order the safety planner ranks the barriers in (its fixed one, if set)."""
            return planner.fixed_order or (tuple(interaction.order) if interaction
                                           else tuple(range(len(obstacles))))

        box_contact = BoxContact(guard, frame, cfg.hlip.step_width, robot.mass,
                             (cfg.probe.max_reach, cfg.probe.kick_apex_height), barrier_order,
                             interaction)
    composition = Composition(
        probing=probing, safety_filter=cfg.safety.filter if safety is not None else None,
        planner_margins=tuple(safety.margins) if safety is not None else None,
        dob=stepping.dob, control_hz=cfg.rates.planner_hz, pd_hz=cfg.rates.pd_hz,
        behaviour_hz=cfg.rates.behaviour_hz,
        safety_hz=cfg.safety.rate_hz if safety is not None else None)
    servos = PdServos(scene.model, robot.gear, robot.ctrl_max)
    return WalkingController(robot, servos, frame, gait, stepping, wbc, behaviour, interaction,
                             perception, composition,
                             round(cfg.rates.pd_hz / cfg.rates.planner_hz), sim_dt,
                             box_contact, stand=cfg.navigation.stand,
                             turn_step_max=cfg.navigation.turn_step_max,
                             behaviour_every=round(cfg.rates.planner_hz / cfg.rates.behaviour_hz))
