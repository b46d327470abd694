"""The mission state machine (SPEC §7), stepped by hand."""

from swarm_agent.core.mission import Mission, MissionEvent, MissionState

E, S = MissionEvent, MissionState


def _flying(goals=((10.0, 0.0),), now=0.0) -> Mission:
    m = Mission(goals=goals)
    assert m.handle(E.PREPARE, now) is not None
    assert m.handle(E.READY, now + 5) is not None
    assert m.handle(E.START, now + 10) is not None
    assert m.state is S.FLYING
    return m


def test_nominal_sequence_and_mission_clock_excludes_takeoff_and_landing():
    m = _flying()
    assert m.mission_time_s(12.0) == 2.0
    tr = m.handle(E.GOAL_REACHED, 30.0)
    assert tr is not None and tr.new is S.AT_GOAL
    assert m.mission_time_s(100.0) == 20.0  # clock stopped at the goal
    assert m.mission_end_s == 30.0
    assert m.handle(E.LANDED, 40.0) is not None
    assert m.state is S.DONE and m.landed


def test_start_is_ignored_until_hovering_at_start():
    m = Mission(goals=((1.0, 1.0),))
    assert m.handle(E.START, 0.0) is None
    m.handle(E.PREPARE, 0.0)
    assert m.handle(E.START, 1.0) is None
    assert m.state is S.PREPARING


def test_stop_holds_and_pauses_clock_then_start_resumes():
    m = _flying()
    tr = m.handle(E.STOP, 15.0)
    assert tr is not None and tr.new is S.AT_START
    assert m.mission_time_s(50.0) == 5.0
    m.handle(E.START, 50.0)
    assert m.state is S.FLYING
    assert m.mission_time_s(52.0) == 7.0


def test_several_goals_visited_in_order():
    m = _flying(goals=((10.0, 0.0), (10.0, 10.0)))
    assert m.current_goal == (10.0, 0.0)
    tr = m.handle(E.GOAL_REACHED, 20.0)
    assert tr is not None and tr.new is S.FLYING
    assert m.current_goal == (10.0, 10.0)
    m.handle(E.GOAL_REACHED, 30.0)
    assert m.state is S.AT_GOAL and m.finished


def test_land_command_from_any_airborne_state():
    for prep in range(3):
        m = Mission(goals=((1.0, 0.0),))
        m.handle(E.PREPARE, 0.0)
        if prep >= 1:
            m.handle(E.READY, 1.0)
        if prep >= 2:
            m.handle(E.START, 2.0)
        tr = m.handle(E.LAND, 3.0)
        assert tr is not None and tr.new is S.LANDING
        m.handle(E.LANDED, 4.0)
        assert m.state is S.DONE


def test_fault_goes_to_alarm_which_is_final():
    m = _flying()
    tr = m.handle(E.FAULT, 12.0, "task planner died")
    assert tr is not None and tr.new is S.ALARM
    assert m.alarm_reason == "task planner died"
    for ev in (E.START, E.STOP, E.LAND, E.GOAL_REACHED, E.READY, E.FAULT):
        assert m.handle(ev, 13.0) is None
    assert m.state is S.ALARM
    m.handle(E.LANDED, 20.0)
    assert m.landed and m.state is S.ALARM
    assert m.mission_time_s(100.0) == 2.0


def test_goal_reached_only_counts_while_flying():
    m = Mission(goals=((1.0, 0.0),))
    m.handle(E.PREPARE, 0.0)
    assert m.handle(E.GOAL_REACHED, 1.0) is None
    assert m.goal_index == 0


def test_restart_clock_excludes_the_offboard_warm_up():
    m = _flying()  # FLYING from t = 10
    m.restart_clock(11.5)  # offboard accepted 1.5 s later
    assert m.mission_time_s(21.5) == 10.0
    m.handle(E.STOP, 21.5)
    m.restart_clock(30.0)  # not running: no effect
    assert m.mission_time_s(40.0) == 10.0
