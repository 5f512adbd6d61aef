"""The launcher: ``play`` (one game as separate processes, from flags or a team file) and
``study`` (a person's series of games), above the rooms whose processes they start
(the team runtime, the tracker, the operators) and below the batch work (deploy)."""

# the processes a game starts, each a subcommand run alone in a child: its module
CHILDREN = {
    "router": "swarm.router",
    "world": "swarm.world",
    "agent": "swarm.agent",
    "ros2-robot": "swarm.ros2_robot",
    "record": "swarm.recording.recorder",
    "tracker": "tracker.node",
    "operator": "swarm_operator.cli",
}
