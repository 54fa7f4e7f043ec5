"""Writes the corpus of broken inputs (tests/corpus/{graph,world,experiment}/*.toml).

Each file starts with `# expect: TEXT` (what the error must say) and, where the fault has a
line, `# line: N`. The inputs that cannot live in git (a FIFO, a folder, a 2 MB file, a
missing path) are made by the test itself. Run: python3 tests/corpus/make.py
"""

import os

HERE = os.path.dirname(os.path.abspath(__file__))
W = 'world = "../../../config/worlds/world1.toml"'

GRAPH = {
    "empty": ("missing field `world`", None, ""),
    "only-comment": ("missing field `world`", None, "# nothing here\n"),
    "unknown-key": ("unknown field `speed`", 3, f"{W}\n\nspeed = 3\n"),
    "unknown-table": ("unknown field `sensor`", 3, f"{W}\n\n[sensor]\nrange = 3\n"),
    "seed-string": ("invalid type", 2, f'{W}\nseed = "one"\n'),
    "seed-negative": ("invalid value", 2, f"{W}\nseed = -1\n"),
    "seed-too-big": ("", 2, f"{W}\nseed = 18446744073709551616\n"),
    "mode-unknown": ("unknown variant `fast`", 2, f'{W}\nmode = "fast"\n'),
    "rate-zero": ("rate_hz = 0 is out of range", 3, f'{W}\nmode = "realtime"\nrate_hz = 0\n'),
    "rate-tiny": ("rate_hz = 1e-300 is out of range", 2, f"{W}\nrate_hz = 1e-300\n"),
    "rate-nan": ("rate_hz = NaN is out of range", 2, f"{W}\nrate_hz = nan\n"),
    "rate-inf": ("rate_hz = inf is out of range", 2, f"{W}\nrate_hz = inf\n"),
    "rate-huge": ("rate_hz = 1e9 is out of range", 2, f"{W}\nrate_hz = 1e9\n"),
    "rate-negative": ("rate_hz = -20 is out of range", 2, f"{W}\nrate_hz = -20.0\n"),
    "stall-huge": ("stall_warn_s = 1e300 is out of range", 2, f"{W}\nstall_warn_s = 1e300\n"),
    "stall-negative": ("stall_warn_s = -1 is out of range", 2, f"{W}\nstall_warn_s = -1.0\n"),
    "window-huge": ("processes.q-learner.window_s = 1e300 is out of range", 3,
                    f"{W}\n[processes.q-learner]\nwindow_s = 1e300\n"),
    "window-zero": ("processes.sim.window_s = 0 is out of range", 3,
                    f"{W}\n[processes.sim]\nwindow_s = 0.0\n"),
    "backoff-huge": ("processes.motor.backoff_ms = 99999999999 is out of range", 3,
                     f"{W}\n[processes.motor]\nbackoff_ms = 99999999999\n"),
    "restarts-huge": ("processes.motor.max_restarts = 4000000000 is out of range", 3,
                      f"{W}\n[processes.motor]\nmax_restarts = 4000000000\n"),
    "restart-unknown": ("unknown variant `sometimes`", 3,
                        f'{W}\n[processes.sim]\nrestart = "sometimes"\n'),
    "process-unknown": ("no such process", 2, f"{W}\n[processes.logr]\n"),
    "raw-empty": ("[record] raw: an empty path", 3, f'{W}\n[record]\nraw = ""\n'),
    "raw-under-a-file": ("[record] raw: /dev/null/x cannot be made: /dev/null is a file", 3,
                         f'{W}\n[record]\nraw = "/dev/null/x"\n'),
    "readers-past-the-limit": ("'action' would have more than 8 readers", 17,
                               W + "\n" + "".join(
                                   f'[[node]]\nname = "w{k}"\ncommand = ["true"]\nreads = ["action"]\n'
                                   for k in range(4))),
    "process-other-body": ("no such process", 2, f"{W}\n[processes.khepera]\n"),
    "kohonen-overflow": ("at most 512 neurons", 4,
                         f'{W}\n[sensory_map]\nkind = "kohonen"\nkohonen = {{ rows = 4294967296, cols = 4294967296 }}\n'),
    "kohonen-big": ("at most 512 neurons", 4,
                    f'{W}\n[sensory_map]\nkind = "kohonen"\nkohonen = {{ rows = 100, cols = 100 }}\n'),
    "kohonen-zero": ("rows and cols must be >= 1", 3,
                     f'{W}\n[sensory_map]\nkohonen = {{ rows = 0, cols = 10 }}\n'),
    "ng-huge": ("at most 512 neurons", 3, f"{W}\n[sensory_map]\nneural_gas = {{ neurons = 100000 }}\n"),
    "ng-zero": ("neurons must be >= 1", 3, f"{W}\n[sensory_map]\nneural_gas = {{ neurons = 0 }}\n"),
    "map-kind-unknown": ("unknown variant `som`", 3, f'{W}\n[sensory_map]\nkind = "som"\n'),
    "sensors-five": ("robot.sensors = 5: a robot has 3 sensors", 4, f"{W}\n\n[robot]\nsensors = 5\n"),
    "sensors-bearings-short": ("robot.sensor_bearings_deg holds 3 directions for 8 sensors", 5,
                               f"{W}\n\n[robot]\nsensors = 8\nsensor_bearings_deg = [60, 0, -60]\n"),
    "sensors-place-nan": ("robot.sensor_places_deg must hold finite angles in degrees, not NaN", 4,
                          f"{W}\n\n[robot]\nsensor_places_deg = [0, nan, 0]\n"),
    "activation-floor": ("activation_floor = 1 must be in (0, 1)", 3,
                         f"{W}\n[sensory_map]\nactivation_floor = 1.0\n"),
    "selector-unknown": ("unknown variant `greedy`", 3, f'{W}\n[q_learner]\nselector = "greedy"\n'),
    "scheme-unknown": ("unknown variant", 3, f'{W}\n[learning]\nscheme = "sometimes"\n'),
    "world-missing": ("cannot read the world file", 1, 'world = "no-such-world.toml"\n'),
    "world-folder": ("is a folder", 1, 'world = "."\n'),
    "world-number": ("invalid type", 1, "world = 3\n"),
    "duplicate-key": ("duplicate key", 3, f"{W}\nseed = 1\nseed = 2\n"),
    "duplicate-table": ("duplicate key", 3, f"{W}\n[motor]\n[motor]\n"),
    "unicode-key": ("unknown field `größe`", 2, f'{W}\n"größe" = 1\n'),
    "unicode-world": ("cannot read the world file", 1, 'world = "wörld-☃.toml"\n'),
    "syntax": ("", 2, f"{W}\nseed = \n"),
    "unterminated-string": ("", 1, 'world = "config/worlds/world1.toml\n'),
    "body-unknown": ("unknown variant `roomba`", 2, f'{W}\nbody = "roomba"\n'),
    "khepera-baud": ("khepera.baud = 4800", 4, f'{W}\nbody = "khepera"\n[khepera]\nbaud = 4800\n'),
    "khepera-port-null": ("khepera.port = \"/dev/null\": it is a character device but not a terminal",
                          4, f'{W}\nbody = "khepera"\n[khepera]\nport = "/dev/null"\n'),
    "khepera-port-folder": ("it is a directory, not a serial port", 4,
                            f'{W}\nbody = "khepera"\n[khepera]\nport = "/tmp"\n'),
    "khepera-port-file": ("it is a regular file, not a serial port", 4,
                          f'{W}\nbody = "khepera"\n[khepera]\nport = "/etc/passwd"\n'),
    "khepera-settle": ("khepera.settle_ms = 500", 4,
                       f'{W}\nbody = "khepera"\n[khepera]\nsettle_ms = 500\n'),
    "khepera-give-up-nan": ("khepera.connect_timeout_s = NaN", 4,
                            f'{W}\nbody = "khepera"\n[khepera]\nconnect_timeout_s = nan\n'),
    "checkpoint-zero": ("checkpoint.every = 0 is out of range", 3, f"{W}\n[checkpoint]\nevery = 0\n"),
    "snapshots-zero": ("snapshots.every = 0 is out of range", 3, f"{W}\n[snapshots]\nevery = 0\n"),
    "viewer-port-string": ("invalid type", 3, f'{W}\n[logger]\nviewer_port = "x"\n'),
    "viewer-port-huge": ("invalid value", 3, f"{W}\n[logger]\nviewer_port = 70000\n"),
    "viewer-bind": ("invalid IP address syntax", 3, f'{W}\n[logger]\nviewer_bind = "localhost"\n'),
    "robot-radius": ("robot.radius", 3, f"{W}\n[robot]\nradius = -1.0\n"),
    "robot-step-huge": ("robot.step_cm", 3, f"{W}\n[robot]\nstep_cm = 1e300\n"),
    "array-for-table": ("invalid type", 2, f"{W}\nrobot = [1, 2]\n"),
    # Issue 29: names and limits a careless user gets wrong.
    "node-named-khepera": ('[[node]] name = "khepera": taken', 3,
                           f'{W}\n[[node]]\nname = "khepera"\ncommand = ["true"]\n'),
    "node-window-nan": ("[[node]] w window_s = NaN is out of range", 3,
                        f'{W}\n[[node]]\nname = "w"\ncommand = ["true"]\nwindow_s = nan\n'),
    "node-window-negative": ("[[node]] w window_s = -1 is out of range", 3,
                             f'{W}\n[[node]]\nname = "w"\ncommand = ["true"]\nwindow_s = -1.0\n'),
    "host-name-path": ("'a/../../x' is no host name", 4,
                       f'{W}\nname = "lab"\n[hosts."a/../../x"]\nruns = ["body", "motor"]\nlisten = ["tcp/127.0.0.1:17447"]\n[hosts.learner]\nruns = ["sensory-map", "q-learner"]\nconnect = ["tcp/127.0.0.1:17447"]\n'),
    "host-runs-nothing": ("hosts.idle.runs is empty", 4,
                          f'{W}\nname = "lab"\n[hosts.idle]\nruns = []\nlisten = ["tcp/127.0.0.1:17447"]\n[hosts.robot]\nruns = ["body", "motor", "sensory-map", "q-learner"]\nconnect = ["tcp/127.0.0.1:17447"]\n'),
    # A graph on two hosts (issue 14).
    "hosts-one": ("is the only host", 4,
                  f'{W}\nname = "lab"\n[hosts.robot]\nruns = ["body", "motor", "sensory-map", "q-learner"]\nlisten = ["tcp/127.0.0.1:17447"]\n'),
    "hosts-no-name": ("needs a `name`", 3,
                      f'{W}\n[hosts.robot]\nruns = ["body", "motor"]\nlisten = ["tcp/127.0.0.1:17447"]\n[hosts.learner]\nruns = ["sensory-map", "q-learner"]\nconnect = ["tcp/127.0.0.1:17447"]\n'),
    "hosts-twice": ("runs on host 'learner' already", 7,
                    f'{W}\nname = "lab"\n[hosts.learner]\nruns = ["sensory-map", "q-learner", "motor"]\nlisten = ["tcp/127.0.0.1:17447"]\n[hosts.robot]\nruns = ["body", "motor"]\nconnect = ["tcp/127.0.0.1:17447"]\n'),
    "hosts-missing-role": ("no host runs 'q-learner'", 4,
                           f'{W}\nname = "lab"\n[hosts.learner]\nruns = ["sensory-map"]\nlisten = ["tcp/127.0.0.1:17447"]\n[hosts.robot]\nruns = ["body", "motor"]\nconnect = ["tcp/127.0.0.1:17447"]\n'),
    "hosts-unknown-role": ("no process 'mapper'", 4,
                           f'{W}\nname = "lab"\n[hosts.learner]\nruns = ["mapper", "q-learner"]\nlisten = ["tcp/127.0.0.1:17447"]\n[hosts.robot]\nruns = ["body", "motor"]\nconnect = ["tcp/127.0.0.1:17447"]\n'),
    "hosts-bad-endpoint": ("no port", 8,
                           f'{W}\nname = "lab"\n[hosts.learner]\nruns = ["sensory-map", "q-learner"]\nlisten = ["tcp/127.0.0.1:17447"]\n[hosts.robot]\nruns = ["body", "motor"]\nconnect = ["tcp/127.0.0.1"]\n'),
    "hosts-no-listener": ("no host listens", 4,
                          f'{W}\nname = "lab"\n[hosts.learner]\nruns = ["sensory-map", "q-learner"]\nconnect = ["tcp/127.0.0.1:17447"]\n[hosts.robot]\nruns = ["body", "motor"]\nconnect = ["tcp/127.0.0.1:17447"]\n'),
    "hosts-unreached": ("neither listens nor connects", 7,
                        f'{W}\nname = "lab"\n[hosts.learner]\nruns = ["sensory-map", "q-learner"]\nlisten = ["tcp/127.0.0.1:17447"]\n[hosts.robot]\nruns = ["body", "motor"]\n'),
    "hosts-bad-name": ("is no graph name", 2,
                       f'{W}\nname = "lab/one"\n'),
    "hosts-unknown-key": ("unknown field `port`", 6,
                          f'{W}\nname = "lab"\n[hosts.learner]\nruns = ["sensory-map", "q-learner"]\nlisten = ["tcp/127.0.0.1:17447"]\nport = 3\n'),
    "hosts-endpoint-bracket": ("'[::1' is no address", 8,
                               f'{W}\nname = "lab"\n[hosts.learner]\nruns = ["sensory-map", "q-learner"]\nlisten = ["tcp/127.0.0.1:17447"]\n[hosts.robot]\nruns = ["body", "motor"]\nconnect = ["tcp/[::1:17447"]\n'),
    "hosts-zenoh-config-a-folder": ("hosts.robot.zenoh_config: .: the Zenoh config is a folder", 7,
                                   f'{W}\nname = "lab"\n[hosts.learner]\nruns = ["sensory-map", "q-learner"]\nlisten = ["tcp/127.0.0.1:17447"]\n[hosts.robot]\nruns = ["body", "motor"]\nzenoh_config = "."\n'),
    "hosts-iceoryx2-config-a-folder": ("hosts.robot.iceoryx2_config: .: the iceoryx2 config is a folder", 7,
                                      f'{W}\nname = "lab"\n[hosts.learner]\nruns = ["sensory-map", "q-learner"]\nlisten = ["tcp/127.0.0.1:17447"]\n[hosts.robot]\nruns = ["body", "motor"]\nconnect = ["tcp/127.0.0.1:17447"]\niceoryx2_config = "."\n'),
    "hosts-iceoryx2-config-garbage": ("hosts.robot.iceoryx2_config: iceoryx2 cannot use", 7,
                                      f'{W}\nname = "lab"\n[hosts.learner]\nruns = ["sensory-map", "q-learner"]\nlisten = ["tcp/127.0.0.1:17447"]\n[hosts.robot]\nruns = ["body", "motor"]\nconnect = ["tcp/127.0.0.1:17447"]\niceoryx2_config = "../../../README.md"\n'),
    # Issue 30: closed to strangers by default.
    "hosts-open-endpoint": ("hosts.learner.listen: 'tcp/0.0.0.0:17447' is open to anyone", 5,
                            f'{W}\nname = "lab"\n[hosts.learner]\nruns = ["sensory-map", "q-learner"]\nlisten = ["tcp/0.0.0.0:17447"]\n[hosts.robot]\nruns = ["body", "motor"]\nconnect = ["tcp/10.0.0.2:17447"]\n'),
    "hosts-plain-with-keys": ("is neither encrypted nor authenticated, and the host has keys", 5,
                              f'{W}\nname = "lab"\n[hosts.learner]\nruns = ["sensory-map", "q-learner"]\nlisten = ["tcp/0.0.0.0:17447"]\nkeys = "lab-keys"\n[hosts.robot]\nruns = ["body", "motor"]\nconnect = ["tls/10.0.0.2:17447"]\nkeys = "lab-keys"\n'),
    "hosts-tls-without-keys": ("'tls/10.0.0.2:17447' needs certificates", 9,
                               f'{W}\nname = "lab"\n[hosts.learner]\nruns = ["sensory-map", "q-learner"]\nlisten = ["tls/0.0.0.0:17447"]\nkeys = "lab-keys"\n[hosts.robot]\nruns = ["body", "motor"]\nconnect = ["tls/10.0.0.2:17447"]\n'),
    "hosts-keys-empty": ("hosts.learner.keys: an empty path", 6,
                         f'{W}\nname = "lab"\n[hosts.learner]\nruns = ["sensory-map", "q-learner"]\nlisten = ["tls/0.0.0.0:17447"]\nkeys = ""\n[hosts.robot]\nruns = ["body", "motor"]\nconnect = ["tls/10.0.0.2:17447"]\nkeys = ""\n'),
    "hosts-keys-a-file": ("hosts.learner.keys: /dev/null is no folder", 4,
                          f'{W}\nname = "lab"\n[hosts.learner]\nruns = ["sensory-map", "q-learner"]\nlisten = ["tls/0.0.0.0:17447"]\nkeys = "/dev/null"\n[hosts.robot]\nruns = ["body", "motor"]\nconnect = ["tls/10.0.0.2:17447"]\nkeys = "/dev/null"\n'),
    "hosts-ssh-an-option": ("hosts.learner.ssh = \"-oProxyCommand=sh\": not an ssh target", 6,
                            f'{W}\nname = "lab"\n[hosts.learner]\nruns = ["sensory-map", "q-learner"]\nlisten = ["tcp/127.0.0.1:17447"]\nssh = "-oProxyCommand=sh"\n[hosts.robot]\nruns = ["body", "motor"]\nconnect = ["tcp/127.0.0.1:17447"]\n'),
    "hosts-ssh-target-huge": ("hosts.learner.ssh: a target of 10007 characters; an ssh target is user@machine, at most 286", 6,
                              f'{W}\nname = "lab"\n[hosts.learner]\nruns = ["sensory-map", "q-learner"]\nlisten = ["tcp/127.0.0.1:17447"]\nssh = "me@{"a" * 10000}.lab"\n[hosts.robot]\nruns = ["body", "motor"]\nconnect = ["tcp/127.0.0.1:17447"]\n'),
    "hosts-dir-without-ssh": ("hosts.robot.dir: the folder the part runs in over ssh, and the host has no ssh", 9,
                              f'{W}\nname = "lab"\n[hosts.learner]\nruns = ["sensory-map", "q-learner"]\nlisten = ["tcp/127.0.0.1:17447"]\n[hosts.robot]\nruns = ["body", "motor"]\nconnect = ["tcp/127.0.0.1:17447"]\ndir = "/srv/somnav"\n'),
    "hosts-keys-and-insecure": ("keys and insecure = true say opposite things", 6,
                                f'{W}\nname = "lab"\n[hosts.learner]\nruns = ["sensory-map", "q-learner"]\nlisten = ["tls/0.0.0.0:17447"]\nkeys = "lab-keys"\ninsecure = true\n[hosts.robot]\nruns = ["body", "motor"]\nconnect = ["tls/10.0.0.2:17447"]\nkeys = "lab-keys"\n'),
    "hosts-zenoh-config-garbage": ("hosts.robot.zenoh_config: Zenoh cannot use", 7,
                                   f'{W}\nname = "lab"\n[hosts.learner]\nruns = ["sensory-map", "q-learner"]\nlisten = ["tcp/127.0.0.1:17447"]\n[hosts.robot]\nruns = ["body", "motor"]\nzenoh_config = "zenoh-garbage.json5"\n'),
    "hosts-zenoh-config-open": ("its listen endpoint 'tcp/0.0.0.0:17447' is open to anyone", 7,
                                f'{W}\nname = "lab"\n[hosts.learner]\nruns = ["sensory-map", "q-learner"]\nconnect = ["tcp/127.0.0.1:17447"]\n[hosts.robot]\nruns = ["body", "motor"]\nzenoh_config = "zenoh-open.json5"\n'),
    "hosts-zenoh-config-scouting": ("multicast scouting is on", 7,
                                    f'{W}\nname = "lab"\n[hosts.learner]\nruns = ["sensory-map", "q-learner"]\nconnect = ["tcp/127.0.0.1:17447"]\n[hosts.robot]\nruns = ["body", "motor"]\nzenoh_config = "zenoh-scouting.json5"\n'),
    "node-command-missing": ("'no-such-program-zz' is found in no folder of $PATH", 5,
                             f'{W}\n[[node]]\nname = "x"\nreads = ["action"]\ncommand = ["no-such-program-zz"]\n'),
    "process-command-missing": ("'./no-such-policy.py' is no executable file", 3,
                                f'{W}\n[processes.q-learner]\ncommand = ["./no-such-policy.py"]\n'),
    "zenoh-discover-zero": ("zenoh.discover_ms = 0 is out of range", 10,
                        f'{W}\nname = "lab"\n[hosts.learner]\nruns = ["sensory-map", "q-learner"]\nlisten = ["tcp/127.0.0.1:17447"]\n[hosts.robot]\nruns = ["body", "motor"]\nconnect = ["tcp/127.0.0.1:17447"]\n[zenoh]\ndiscover_ms = 0\n'),
    # Live parameters (issue 31): the schedule is checked in step order, at its [[change]].
    "change-out-of-range": ("[[change]] at = 900: q_learner.alpha = 2 must be in (0, 1]", 5,
                            f'{W}\n[[change]]\nat = 400\nset = {{ "learning.frozen" = true }}\n'
                            f'[[change]]\nat = 900\nset = {{ "q_learner.alpha" = 2.0 }}\n'),
    "change-not-live": ("sensory_map.kind cannot change live: the map's neurons", 2,
                        f'{W}\n[[change]]\nat = 10\nset = {{ "sensory_map.kind" = "kohonen" }}\n'
                        f'[[change]]\nat = 20\nset = {{ "learning.frozen" = true }}\n'
                        f'[sensory_map]\nkind = "neural_gas"\n'),
    "change-twice": ("two changes of learning.frozen at step 10; keep one", 5,
                     f'{W}\n[[change]]\nat = 10\nset = {{ "learning.frozen" = true }}\n'
                     f'[[change]]\nat = 10\nset = {{ "learning.frozen" = false }}\n'),
    "change-unquoted-key": ('learning is a table: write each key whole and in quotes', 2,
                            f'{W}\n[[change]]\nat = 10\nset = {{ learning.frozen = true }}\n'),
    "change-motor": ("motor.turn_deg cannot change live: the body moves by the same geometry", 2,
                     f'{W}\n[[change]]\nat = 10\nset = {{ "motor.turn_deg" = 10.0 }}\n'),
    "change-rate-lockstep": ("rate_hz cannot change live: it paces a realtime graph", 2,
                             f'{W}\n[[change]]\nat = 10\nset = {{ "rate_hz" = 40.0 }}\n'),
    "change-world-broken": ("mover-one-point.toml:10: a path needs two waypoints", 2,
                            f'{W}\n[[change]]\nat = 10\nset = {{ world = "../world/mover-one-point.toml" }}\n'),
    "change-world-missing": ("cannot read the world file", 2,
                             f'{W}\n[[change]]\nat = 10\nset = {{ world = "no-such-world.toml" }}\n'),
    "change-at-zero": ("[[change]] at = 0: steps count from 1", 2,
                       f'{W}\n[[change]]\nat = 0\nset = {{ "learning.frozen" = true }}\n'),
    "change-nan": ("q_learner.temperature = nan or inf: give a finite number", 2,
                   f'{W}\n[[change]]\nat = 5\nset = {{ "q_learner.temperature" = nan }}\n'),
    "change-at-huge": ("a step is at most 9223372036854775807", 2,
                       f'{W}\n[[change]]\nat = 18446744073709551615\nset = {{ "learning.frozen" = true }}\n'),
    "watchdog-huge": ("motor.watchdog_ms = 9223372036854775807 is out of range", 3,
                      f"{W}\n[motor]\nwatchdog_ms = 9223372036854775807\n"),
}

WORLD_HEAD = 'name = "corpus"\n'
BOX = "outer = [[0, 0], [80, 0], [80, 60], [0, 60], [0, 0]]\n"
START = "[start]\nx = 10.0\ny = 10.0\nheading_deg = 0.0\n"

WORLD = {
    "empty": ("missing field", None, ""),
    "coords-huge": ("beyond ±2000 cm", 2,
                    WORLD_HEAD + "outer = [[0, 0], [1e12, 0], [1e12, 1e12], [0, 1e12], [0, 0]]\n" + START),
    "coords-nan": ("not finite", 2, WORLD_HEAD + "outer = [[0, 0], [nan, 0], [80, 60], [0, 60], [0, 0]]\n" + START),
    "start-huge": ("beyond ±2000 cm", 3, WORLD_HEAD + BOX + "[start]\nx = 1e300\ny = 10.0\nheading_deg = 0.0\n"),
    "outer-open": ("is not closed", 2, WORLD_HEAD + "outer = [[0, 0], [80, 0], [80, 60], [0, 60]]\n" + START),
    "outer-crossing": ("crosses itself", 2,
                       WORLD_HEAD + "outer = [[0, 0], [80, 60], [80, 0], [0, 60], [0, 0]]\n" + START),
    "outer-few": ("at least 3 corners", 2, WORLD_HEAD + "outer = [[0, 0], [80, 0], [0, 0]]\n" + START),
    "outer-flat": ("crosses itself", 2, WORLD_HEAD + "outer = [[0, 0], [40, 0], [80, 0], [40, 0], [0, 0]]\n" + START),
    "start-outside": ("outside the outer wall", 3,
                      WORLD_HEAD + BOX + "[start]\nx = 100.0\ny = 10.0\nheading_deg = 0.0\n"),
    "start-in-box": ("inside the box", 3,
                     WORLD_HEAD + BOX + "[start]\nx = 30.0\ny = 30.0\nheading_deg = 0.0\n"
                     "\n[[box]]\nmin = [20, 20]\nmax = [40, 40]\n"),
    "start-against-wall": ("is not free", 3,
                           WORLD_HEAD + BOX + "[start]\nx = 1.0\ny = 30.0\nheading_deg = 0.0\n"),
    "box-inverted": ("is not below-left", 8, WORLD_HEAD + BOX + START + "\n[[box]]\nmin = [40, 40]\nmax = [20, 20]\n"),
    "box-outside": ("lies outside the outer wall", 8, WORLD_HEAD + BOX + START + "\n[[box]]\nmin = [70, 50]\nmax = [90, 70]\n"),
    "wall-one-point": ("at least two points", 8, WORLD_HEAD + BOX + START + "\n[[wall]]\npoints = [[40, 0]]\n"),
    "wall-no-length": ("to the same point", 8,
                       WORLD_HEAD + BOX + START + "\n[[wall]]\npoints = [[40, 10], [40, 10]]\n"),
    "pocket-lip": ("pocket lip", 8, WORLD_HEAD + BOX + START +
                   "\n[[pocket]]\nat = [40, 30]\nfacing_deg = 0.0\nwidth = 10.0\ndepth = 8.0\nlip = 6.0\n"),
    "pocket-width": ("width > 0", 8, WORLD_HEAD + BOX + START +
                     "\n[[pocket]]\nat = [40, 30]\nfacing_deg = 0.0\nwidth = 0.0\ndepth = 8.0\n"),
    "unknown-key": ("unknown field `colour`", 3, WORLD_HEAD + BOX + 'colour = "red"\n' + START),
    "outer-many": ("at most 1000", None, WORLD_HEAD + "outer = ["
                   + ", ".join(f"[{(i % 2) * 0.5 + i * 0.01:.3f}, {i * 0.01:.3f}]" for i in range(1200))
                   + "]\n" + START),
    "start-missing": ("missing field `start`", None, WORLD_HEAD + BOX),
    "mover-one-point": ("a path needs two waypoints or more", 8, WORLD_HEAD + BOX + START +
                        "\n[[mover]]\ndisc = 2.0\npath = [[40, 30]]\nspeed = 0.5\n"),
    "mover-speed-nan": ("speed = NaN", 8, WORLD_HEAD + BOX + START +
                        "\n[[mover]]\ndisc = 2.0\npath = [[40, 30], [50, 30]]\nspeed = nan\n"),
    "mover-in-wall": ("starts inside a wall", 8, WORLD_HEAD + BOX + START +
                      "\n[[mover]]\nbox = [10, 10]\nat = [3, 30]\n"),
    "mover-through-wall": ("runs into a wall", 8, WORLD_HEAD + BOX + START +
                           "\n[[mover]]\ndisc = 2.0\npath = [[30, 30], [50, 30]]\nspeed = 0.5\n"
                           "\n[[box]]\nmin = [38, 20]\nmax = [42, 40]\n"),
    "mover-on-start": ("covers the robot's start", 8, WORLD_HEAD + BOX + START +
                       "\n[[mover]]\ndisc = 2.0\nat = [10, 10]\n"),
    "mover-near-robot": ("overlaps the body", 8, WORLD_HEAD + BOX + START +
                         "\n[[mover]]\ndisc = 1.0\nat = [13, 10]\n"),
}

EXP_HEAD = '[defaults]\nworld = "../../../config/worlds/world1.toml"\n\n[[condition]]\nname = "c"\n'

EXPERIMENT = {
    "empty": ("no [[condition]]", None, ""),
    "steps-huge": ("steps = 18446744073709551615 is out of range", 1, "steps = 18446744073709551615\n" + EXP_HEAD),
    "steps-zero": ("steps = 0 is out of range", 1, "steps = 0\n" + EXP_HEAD),
    "seeds-huge": ("seeds = 18446744073709551615 is out of range", 1, "seeds = 18446744073709551615\n" + EXP_HEAD),
    "first-seed-max": ("first_seed = 18446744073709551615 is out of range", 1,
                       "first_seed = 18446744073709551615\n" + EXP_HEAD),
    "good-reward-nan": ("good_reward = NaN is out of range", 1, "good_reward = nan\n" + EXP_HEAD),
    "kohonen-overflow": ("at most 512 neurons", 4,
                         EXP_HEAD + 'sensory_map.kind = "kohonen"\nsensory_map.kohonen = { rows = 4294967296, cols = 4294967296 }\n'),
    "unknown-key": ("unknown field `stepz`", 1, "stepz = 10\n" + EXP_HEAD),
    "no-name": ("name", 4, '[defaults]\nworld = "../../../config/worlds/world1.toml"\n\n[[condition]]\nq_learner.selector = "random"\n'),
    "baseline-missing": ("is not a condition of this file", None, EXP_HEAD + 'baseline = "nope"\n'),
}


def write(kind, table):
    for name, (expect, line, body) in table.items():
        head = f"# expect: {expect}\n"
        if line is not None:
            # The two header lines shift the body's lines.
            head += f"# line: {line + 2}\n"
        else:
            head += "# line: none\n"
        with open(os.path.join(HERE, kind, name + ".toml"), "w", encoding="utf-8") as f:
            f.write(head + body)


write("graph", GRAPH)
# A Zenoh config Zenoh takes, listening on every interface with nothing to authenticate peers.
with open(os.path.join(HERE, "graph", "zenoh-open.json5"), "w", encoding="utf-8") as f:
    f.write('{ mode: "peer", listen: { endpoints: ["tcp/0.0.0.0:17447"] },\n'
            '  scouting: { multicast: { enabled: false } } }\n')
# One whose links are loopback only, but that scouts by multicast (Zenoh's default).
with open(os.path.join(HERE, "graph", "zenoh-scouting.json5"), "w", encoding="utf-8") as f:
    f.write('{ mode: "peer", listen: { endpoints: ["tcp/127.0.0.1:17447"] } }\n')
# One Zenoh's json5 parser refuses.
with open(os.path.join(HERE, "graph", "zenoh-garbage.json5"), "w", encoding="utf-8") as f:
    f.write('{ mode: "peer", listen: { endpoints: [\n')
write("world", WORLD)
write("experiment", EXPERIMENT)
with open(os.path.join(HERE, "graph", "binary.toml"), "wb") as f:
    f.write(b"# expect: not UTF-8\n# line: none\n" + bytes([0xFF, 0xFE, 0x00, 0x01]) + b"\n")
with open(os.path.join(HERE, "world", "binary.toml"), "wb") as f:
    f.write(b"# expect: not UTF-8\n# line: none\n" + bytes([0x80, 0x81, 0x82]) + b"\n")
print(len(GRAPH) + len(WORLD) + len(EXPERIMENT) + 2, "files")
