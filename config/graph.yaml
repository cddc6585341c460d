# ROS 2 parameters of the node graph (rcl's own format), for running nodes by hand; keyed /**/NODE so
# they apply in any namespace (-r __ns:=/fish1):
#   ros2 run robofish_ros fish_dynamics --ros-args --params-file config/graph.yaml
# scripts/run_stack.py writes the same set (with the run's protocol, policy, bag) to RUN/params.yaml.
# Physical constants are not here: they live in config/fish.yaml, cpg.yaml, tasks.yaml, ... with
# unit and reason; every node reads them (parameter config_dir, '' = the package's).
/**/episode_manager:
  ros__parameters:
    use_sim_time: false        # the manager is the clock
    protocol: target           # one of target, random-start, circle, rect, constant, gust (comma-separated: several); '' = one open-ended episode
    seed: 0                    # protocol seed (0 = the report's draw)
    episodes: 10               # first N episodes of each protocol (0 = all)
    policy: ''                 # '' = the task's shipped TD3 policy
    direct: false              # true for a direct-drive policy (no-CPG baseline): the cpg node plays the servo
    fish: ['']                 # namespaces of the fish's node sets, relative to the manager's; [''] = one fish beside it
    real_time_factor: 0.0      # 0 = lockstep; F > 0 paces periods at F x real time
    stall_timeout: 10.0        # s without progress before the run fails, naming the node
    startup_timeout: 180.0     # s for every node to come up (a cold numba cache compiles for a while)
    display_every: 2           # /markers every N control periods
    path_every: 5              # a /path pose every N control periods
    start: [0.0, 0.0, 0.0]     # open-ended episode: x (m), y (m), psi (rad)
    target: [5.5, 0.0]         # open-ended episode: first goal (m); then /goal_pose
    recorder: ''               # a recorder node to wait for before the first episode
/**/fish_dynamics:
  ros__parameters:
    use_sim_time: true
    physics_flags: 7           # bit 0 damping, 1 tail forces, 2 current
    max_speed: 5.0             # m/s: above it the episode ends as diverged
/**/cpg:
  ros__parameters:
    use_sim_time: true
    lambda_limit: 10.0         # largest |lambda| accepted on /cpg/modulation
/**/current_source:
  ros__parameters:
    use_sim_time: true
    kind: none                 # none | constant | gust | sine (an episode start sets these from its scenario)
    speed: 0.0                 # m/s
    direction: 0.0             # rad, the way the water flows (world frame)
    amplitude: 1.0             # gust A_g, or sine relative amplitude
    shift: 0.0                 # s, gust phase shift
    frequency: 0.1             # Hz, sine
    phase: 0.0                 # rad, sine
/**/range_sensor:
  ros__parameters:
    use_sim_time: true
    noise: true                # the seeded Gaussian noise of config/sensor.yaml
/**/policy:
  ros__parameters:
    use_sim_time: true
    policy: ''                 # builtin:NAME, a .safetensors file, or pid; '' follows each episode's task
    wait_for_scan: true
    max_goal_distance: 50.0    # m: a /goal_pose farther from the fish is rejected
/**/recorder:
  ros__parameters:
    use_sim_time: true
    bag: out/bag               # must not exist
    storage: mcap              # mcap | sqlite3
/**/plant_interface:
  ros__parameters:
    use_sim_time: true
    command_rate: 50.0         # Hz: joint position commands on forward_position_controller/commands (wall clock)
    command_lead: 0.0          # s: each command sent this early (makes up a link's latency)
    watchdog_timeout: 0.3      # s: an older pose or joint state puts the tail in neutral
    estimator_window: 0.15     # s of poses the velocity estimate fits a line through
    max_speed: 5.0             # m/s: above it the episode ends as diverged
/**/fish_plant:
  ros__parameters:
    pose_rate: 100.0           # Hz (motion capture)
    joint_rate: 100.0          # Hz
    latency: 0.0               # s, one way, each direction
    jitter: 0.0                # s: delay = latency + U(-jitter, jitter)
    loss: 0.0                  # probability a message is lost, each direction
    blackout: 0.0              # s without any pose
    blackout_at: 5.0           # s into the first episode
    link_seed: 0
