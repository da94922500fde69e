"""The simulated iiwa on LCM with the bridge in front of it, in one process: what ``digitact demo --lcm`` runs.

The simulator publishes ``IIWA_STATUS`` and follows ``IIWA_COMMAND`` as a
real arm behind drake-iiwa-driver would; the bridge is the same ``LcmBridge``
a real arm gets. Both share one ``lcm.LCM`` (``memq://`` lives in one object)
and one pump.
"""

from dataclasses import dataclass

import lcm

from digitact.clients.client import DigiTactClient
from digitact.clients.lcm_bridge import BridgeStats, LcmBridge
from digitact.clients.lcm_wire import LcmPump
from digitact.clients.rate_limiter import JointLimits
from digitact.clients.sim_robot import SimRobotResult
from digitact.clients.sim_robot_lcm import LcmSimRobot
from digitact.clients.simulation.scenario_files import Scenario
from digitact.service.models import RobotModel

__all__ = ["LcmRobotResult", "run_lcm_robot"]


@dataclass
class LcmRobotResult:
    """The simulator's run and what the bridge did."""

    sim: SimRobotResult
    bridge: BridgeStats
    statuses_published: int


def run_lcm_robot(
    scenario: Scenario,
    client: DigiTactClient,
    *,
    url: str = "memq://",
    robot_id: str | None = None,
    realtime: bool = True,
    limits: JointLimits | None = None,
    meshcat=None,
    bridge_hook=None,
) -> LcmRobotResult:
    """Runs ``scenario``'s simulated arm on LCM ``url`` through a bridge to ``client``'s service until it is over.

    ``bridge_hook(bridge)`` is called before anything runs (tests use it to watch the wire).
    """
    model = RobotModel()
    lc = lcm.LCM(url)
    bridge = LcmBridge(
        lc,
        client,
        robot_id or scenario.robot_id,
        limits or JointLimits.from_model(model),
        position_lower=model.position_lower,
        position_upper=model.position_upper,
        lcm_url=url,
    )
    robot = LcmSimRobot(scenario, lc, realtime=realtime, meshcat=meshcat)
    if bridge_hook is not None:
        bridge_hook(bridge)
    pump = LcmPump(lc).start()
    bridge.start()
    try:
        if not bridge.connected.wait(10.0):
            raise TimeoutError(f"the bridge could not reach the service at {client.target}")
        sim = robot.run()
    finally:
        pump.stop()
        bridge.close()
    return LcmRobotResult(sim, bridge.stats, robot.statuses_published)
