"""Every parameter of the sim-side nodes, one table a node (``herding_ros.param_spec.Param``):
docs/INTERFACES.md documents the same rows, and tests/nodes/test_contract.py holds the two together."""

from __future__ import annotations

from herding_ros.param_spec import Param, scenario_value

CLOCKS = ("lockstep", "realtime")

SHEEP_SIM = (
    Param("clock", "lockstep", f"Simulation clock ({' | '.join(CLOCKS)}).", choices=CLOCKS),
    Param(
        "command_timeout",
        lambda _s, v: 30.0 if v["clock"] == "lockstep" else 0.5,
        "Seconds to wait for a live dog's command (lockstep: a last resort) or to hold one (realtime).",
        lo=1e-3,
        hi=600.0,
    ),
    Param(
        "pose_noise",
        0.0,
        "Std of Gaussian noise on published positions, m (0: the scenario's world.pose_noise.position).",
        lo=0.0,
        hi=1.0,
    ),
    Param("latency", 0.0, "Delay before a frame is published, s.", lo=0.0, hi=5.0),
    Param(
        "mocap_rate",
        0.0,
        "Pose frames per second (a Vicon's 100 Hz); 0: one per control period (1/dt). A whole "
        "number of frames per period: the dogs answer every one that starts a period.",
        lo=0.0,
        hi=1000.0,
    ),
    Param(
        "expected_subscribers",
        lambda s, _v: len(s.dogs),
        "Subscribers each sheep pose topic must have before frame 0 (dogs + monitor).",
        lo=0,
        hi=10000,
        integer=True,
    ),
    Param(
        "expected_frame_subscribers",
        0,
        "Subscribers frame_topic must have before frame 0 (the dogs that read whole frames).",
        lo=0,
        hi=10000,
        integer=True,
    ),
    Param(
        "expected_bridge_subscribers",
        lambda s, _v: 1 if s.kinematics == "unicycle" else 0,
        "Subscribers each dog's pose topic must have before frame 0 besides expected_subscribers "
        "(its bridge; unicycles need one to move).",
        lo=0,
        hi=10000,
        integer=True,
    ),
    Param("discovery_timeout", 30.0, "Seconds to wait for the graph.", lo=0.0, hi=3600.0),
    Param("out_dir", "", "Folder for sim_summary.json and progress (optional)."),
    Param(
        "seed",
        scenario_value("world.seed"),
        "Seed of the pose noise (default: the scenario's world.seed).",
        lo=0,
        hi=2**31 - 1,
        integer=True,
    ),
    Param("fault_freeze", "", "Fault: 'body@t:d,...' poses not published in [t, t+d)."),
    Param("fault_nan", "", "Fault: 'body@t,...' a NaN pose at t."),
    Param("fault_glitch", "", "Fault: 'body@t:metres,...' the pose at t that far off (+x)."),
    Param("fault_swap", "", "Fault: 'body+body@t:d,...' the two bodies' poses exchanged in [t, t+d)."),
    Param("fault_kill", "", "Fault: 'process@t,...' the launcher kills at t; the frame is held for it."),
    Param("fault_restart", "", "Fault: 'process@t,...' the launcher starts again at t; the frame is held for it."),
)

MONITOR = (
    Param("out_dir", "", "Folder for run.mcap, trajectory.csv, summary.json and plots."),
    Param("record", True, "Record every topic to run.mcap."),
    Param("plots", True, "Draw the run's figures at the end (trajectories, h, speeds)."),
    Param("animate", False, "Also write run.gif at the end."),
    Param(
        "marker_period",
        0.1,
        "Wall seconds between marker updates (at least five times what building one costs).",
        lo=0.0,
        hi=60.0,
    ),
    Param(
        "live_port",
        0,
        "Serve the run over the Foxglove WebSocket protocol on this port (0: off).",
        lo=0,
        hi=65535,
        integer=True,
    ),
    Param("live_host", "127.0.0.1", "Address the live view listens on."),
    Param("live_all_topics", False, "Serve every recorded topic live, not only the scene and the status."),
    Param(
        "record_nominal",
        False,
        "Also record each dog's /<dog>/nominal_velocity (a planner's nominals; herd run --nominal).",
        read_only=True,
    ),
    Param(
        "wait_for_writers",
        0.0,
        "Seconds to wait, before reading any pose, for every command, status and multiplier "
        "writer to match (a simulator starts on the monitor's pose readers, so nothing the "
        "nodes send is missed); 0: read poses at once (a mocap driver that does not wait).",
        lo=0.0,
        hi=3600.0,
    ),
)

NOMINAL_PLAYER = (
    Param("nominal", "", "File of nominal velocities: .npy of (steps, dogs, 2), m/s.", read_only=True),
    Param(
        "other_readers",
        0,
        "Readers of each nominal topic besides the dogs (a recorder) to wait for before playing.",
        lo=0,
        hi=1000,
        integer=True,
        read_only=True,
    ),
)

SHEEP_NODE = ()  # the common parameters only

TABLES = {"sheep_sim": SHEEP_SIM, "monitor": MONITOR, "nominal_player": NOMINAL_PLAYER, "sheep_node": SHEEP_NODE}
