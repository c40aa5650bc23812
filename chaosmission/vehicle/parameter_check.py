"""The pre-flight parameter check on a live vehicle, before anything is uploaded.

The vehicle's parameters are read and checked against what the sortie needs
(:mod:`chaosmission.mission.preflight`), and the sortie is timed again with the vehicle's own
flight parameters against the endurance it was planned for: a problem is one line each and
exit code 2, with nothing uploaded. Asked to, the check sets the needed values and reads them
back; skipped, it says so.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from chaosmission.core.errors import ParameterProblem
from chaosmission.mission.preflight import bundle_needs, check, checked_parameters, mission_facts
from chaosmission.vehicle.sortie import Say, Sortie, endurance_problem, tracking_allowance

if TYPE_CHECKING:  # mavsdk is loaded only by the commands that talk to a vehicle
    from chaosmission.vehicle.session import VehicleSession

#: Rounds of --set-params: enabling ArduPilot's fence brings its circle and altitude fences
#: into force, which may need setting in turn.
SET_PARAMS_ROUNDS = 3


async def preflight(vehicle: VehicleSession, sortie: Sortie, say: Say, *, skip: bool,
                    set_params: bool, endurance_min: float | None) -> None:
    """Check the vehicle's parameters against the sortie (or say that the check is
    skipped); with ``set_params``, set what is wrong, then check again. Raises
    :class:`ParameterProblem` with one line per problem left."""
    if skip:
        say("parameter check skipped (--no-param-check): the vehicle's fences, speed limits "
            "and acceptance radius were not checked against this sortie")
        return
    facts = mission_facts(sortie.bundle)
    needs = bundle_needs(facts, tracking_allowance(sortie))
    names = checked_parameters(facts.firmware)
    values = await vehicle.read_parameters(names)
    problems = check(needs, values)
    for _ in range(SET_PARAMS_ROUNDS if set_params else 0):
        if not problems:
            break
        for problem in problems:  # a fix can bring a rule into force: check again after
            got = await vehicle.set_parameter(problem.name, problem.fix)
            say(f"set parameter {problem.name} from {problem.value:g} to {got:g}")
        values = await vehicle.read_parameters(names)
        problems = check(needs, values)
    lines = [problem.line() for problem in problems]
    if not problems:
        lines += endurance_problem(sortie, facts, values, endurance_min)
    if lines:
        hint = "" if set_params else "; --set-params sets the needed values"
        raise ParameterProblem("\n".join([*lines, f"{sortie.path}: not uploaded{hint}"]))
    say(f"vehicle parameters checked: {len(values)} read, none in the way of this sortie")
