hydra:
  run:
    dir: outputs/${now:%Y-%m-%d}/${now:%H-%M-%S}
  sweep:
    dir: multirun/belief_no_lost
    subdir: ${sweep_subdir:${hydra.job.override_dirname}}
  launcher:
    _target_: hydra_plugins.hydra_joblib_launcher.joblib_launcher.JoblibLauncher
    n_jobs: 2
    backend: null
    prefer: processes
    require: null
    verbose: 0
    timeout: null
    pre_dispatch: 2*n_jobs
    batch_size: auto
    temp_folder: null
    max_nbytes: null
    mmap_mode: r
  sweeper:
    _target_: hydra._internal.core_plugins.basic_sweeper.BasicSweeper
    max_batch_size: null
    params:
      noise: default,x7,x3
      arm: baseline,failsafe,belief
      seed: 0,1,2,3,4
  help:
    app_name: failsafe-nav-train
    header: '${hydra.help.app_name} is powered by Hydra.

      '
    footer: 'Powered by Hydra (https://hydra.cc)

      Use --hydra-help to view Hydra specific help

      '
    template: "failsafe-nav-train (python -m failsafe_nav.train): train a DQN navigator\
      \ that acts on a\nlocaliser's pose, then evaluate it on held-out episodes. Outputs\
      \ go to hydra.run.dir.\n\nUsage: failsafe-nav-train [group=option ...] [key=value\
      \ ...]\n       failsafe-nav-train -m key=a,b seed=0,1,2   (a sweep; hydra/launcher=joblib\
      \ runs jobs in parallel)\n\nConfig groups (group=option; the chain is simulator\
      \ -> localiser -> binning -> reward):\n${help_groups:}\n\nMain keys (key=value,\
      \ current values shown):\n  seed=${seed}  device=${device}\n  train.total_frames=${train.total_frames}\
      \  train.frames_per_batch=${train.frames_per_batch}\n  train.validation_every_frames=${train.validation_every_frames}\
      \  train.progress_bar=${train.progress_bar}\n  env.num_envs=${env.num_envs}\
      \  env.max_steps=${env.max_steps}  env.sensor_range=${env.sensor_range} (m)\n\
      \  env.observe_uncertainty=${env.observe_uncertainty}\n  reward.goal_tolerance=${reward.goal_tolerance}\
      \ (m)  reward.goal_confidence=${reward.goal_confidence}\n  eval.episodes=${eval.episodes}\
      \  eval.seed=${eval.seed}  recorder.episodes=${recorder.episodes}\n  resume=RUN_DIR\
      \          continue a run in place\n  map=file map.path=PATH  a map file: a\
      \ path, pkg://PACKAGE/PATH or an example name (bay, crossing, open_field)\n\n\
      Your own options: hydra.searchpath=[file://DIR] adds DIR/<group>/<name>.yaml\
      \ (README: extending).\nShow the composed config: --cfg job   Hydra's own options:\
      \ --hydra-help"
  hydra_help:
    template: 'Hydra (${hydra.runtime.version})

      See https://hydra.cc for more info.


      == Flags ==

      $FLAGS_HELP


      == Configuration groups ==

      Compose your configuration from those groups (For example, append hydra/job_logging=disabled
      to command line)


      $HYDRA_CONFIG_GROUPS


      Use ''--cfg hydra'' to Show the Hydra config.

      '
    hydra_help: ???
  hydra_logging:
    version: 1
    formatters:
      simple:
        format: '[%(asctime)s][HYDRA] %(message)s'
    handlers:
      console:
        class: logging.StreamHandler
        formatter: simple
        stream: ext://sys.stdout
    root:
      level: INFO
      handlers:
      - console
    loggers:
      logging_example:
        level: DEBUG
    disable_existing_loggers: false
  job_logging:
    version: 1
    formatters:
      simple:
        format: '[%(asctime)s][%(name)s][%(levelname)s] - %(message)s'
    handlers:
      console:
        class: logging.StreamHandler
        formatter: simple
        stream: ext://sys.stdout
      file:
        class: logging.FileHandler
        formatter: simple
        filename: ${hydra.runtime.output_dir}/${hydra.job.name}.log
    root:
      level: INFO
      handlers:
      - console
      - file
    disable_existing_loggers: false
  env: {}
  mode: MULTIRUN
  searchpath: []
  callbacks:
    output_dir_check:
      _target_: failsafe_nav.callbacks.OutputDirCheck
    sweep_summary:
      _target_: failsafe_nav.callbacks.SweepSummary
  output_subdir: .hydra
  overrides:
    hydra:
    - hydra/launcher=joblib
    - hydra.launcher.n_jobs=2
    - hydra.sweep.dir=multirun/belief_no_lost
    - hydra.mode=MULTIRUN
    task:
    - +experiment=failsafe_study
    - arm=belief
    - reward.terminate_on_lost=false
    - reward.penalise_lost=false
    - noise=default
    - seed=3,4
  job:
    name: train
    chdir: null
    override_dirname: arm=belief,noise=default,reward.penalise_lost=false,reward.terminate_on_lost=false,seed=3,4
    id: ???
    num: ???
    config_name: config
    env_set: {}
    env_copy: []
    config:
      override_dirname:
        kv_sep: '='
        item_sep: ','
        exclude_keys:
        - experiment
  runtime:
    version: 1.3.8
    version_base: '1.3'
    cwd: <checkout>
    config_sources:
    - path: hydra.conf
      schema: pkg
      provider: hydra
    - path: <checkout>/failsafe_nav/conf
      schema: file
      provider: main
    - path: ''
      schema: structured
      provider: schema
    output_dir: ???
    choices:
      experiment: failsafe_study
      map@eval.maps.bay: file
      map@eval.maps.crossing: file
      arm: belief
      noise: default
      recorder: rerun
      eval: default
      logger: csv
      train: default
      agent: dqn
      reward: belief
      localiser: ekf_slam
      map: mixed
      env: default
      hydra/env: default
      hydra/callbacks: null
      hydra/job_logging: default
      hydra/hydra_logging: default
      hydra/hydra_help: default
      hydra/help: default
      hydra/sweeper: basic
      hydra/launcher: joblib
      hydra/output: default
  verbose: false
seed: 0
device: auto
env:
  num_envs: 32
  dt: 0.25
  max_steps: 200
  sensor_range: 5.0
  landmark_radius: 1.0
  robot_radius: 0.0
  motion_noise:
    v_std: 0.05
    w_std: 0.05
  sensor_noise:
    range_std: 0.05
    bearing_std: 0.02
  linear_velocities:
  - 1.0
  angular_velocities:
  - -2.0
  - -1.0
  - 0.0
  - 1.0
  - 2.0
  n_bins: 36
  normalise_observation: true
  goal_distance_scale: 10.0
  start_clearance: 2.0
  min_goal_distance: 5.0
  max_goal_distance: 12.0
  endpoint_visibility_margin: 1.0
  observe_uncertainty: true
  uncertainty_scale: 1.0
map:
  _target_: failsafe_nav.sim.maps.MixedMap
  components:
    scatter:
      _target_: failsafe_nav.sim.maps.ScatterMap
      size: 30.0
      min_landmarks: 35
      max_landmarks: 50
    clusters:
      _target_: failsafe_nav.sim.maps.ClustersMap
      size: 30.0
      min_clusters: 3
      max_clusters: 6
      cluster_std: 3.0
      min_gap: 6.0
      max_gap: 9.0
      min_landmarks: 15
      max_landmarks: 30
    perimeter:
      _target_: failsafe_nav.sim.maps.PerimeterMap
      size: 30.0
      min_vertices: 5
      max_vertices: 8
      min_radius: 7.0
      max_radius: 12.0
      spacing: 3.2
      jitter: 0.3
      max_landmarks: 40
    corridor:
      _target_: failsafe_nav.sim.maps.CorridorMap
      segments: 3
      min_length: 6.0
      max_length: 10.0
      min_turn: 0.5
      max_turn: 1.4
      half_width: 3.0
      spacing: 2.5
      margin: 5.0
      max_landmarks: 40
  weights:
    scatter: 1.0
    clusters: 1.0
    perimeter: 1.0
    corridor: 1.0
localiser:
  _target_: failsafe_nav.localisation.EKFSLAMLocaliser
  dt: ${env.dt}
  v_std: ${env.motion_noise.v_std}
  w_std: ${env.motion_noise.w_std}
  range_std: ${env.sensor_noise.range_std}
  bearing_std: ${env.sensor_noise.bearing_std}
  association: known
  max_landmarks: 0
  motion_noise_scale: 1.0
  dtype: float64
reward:
  _target_: failsafe_nav.transforms.BeliefReward
  r_lost: -300.0
  r_collision: -300.0
  r_goal: 600.0
  distance_factor: 10.0
  goal_tolerance: 0.5
  min_landmarks: 2
  terminate_on_lost: false
  penalise_lost: false
  goal_confidence: 0.5
  max_position_std: 0.3
  uncertainty_factor: 0.0
agent:
  name: dqn
  hidden_sizes:
  - 512
  - 512
  double_dqn: true
  dueling: false
  gamma: 0.99
  lr: 0.0001
  batch_size: 128
  buffer_size: 1000000
  loss_function: smooth_l1
  target_update: soft
  tau: 0.005
  hard_update_interval: 1000
  eps_init: 1.0
  eps_end: 0.05
  eps_anneal_frames: 250000
  grad_clip: 10.0
  reward_scale: 0.01
  n_steps: 3
train:
  total_frames: 400000
  frames_per_batch: 256
  init_random_frames: 10000
  updates_per_batch: 8
  validation_every_frames: 100000
  validation_episodes: 200
  validation_seed: 12345
  keep_best: true
  checkpoint_every_frames: 100000
  checkpoint_replay_buffer: true
  keep_replay_buffer: false
  auto_resume: true
  log_every_batches: 10
  progress_bar: false
  num_threads: 1
logger:
  backend: csv
  project: failsafe_nav
eval:
  episodes: 200
  seed: 54321
  trace_episodes: 2
  under: {}
  maps:
    crossing:
      _target_: failsafe_nav.sim.maps.FileMap
      path: crossing
      sensor_range: ${env.sensor_range}
      landmark_radius: ${env.landmark_radius}
    bay:
      _target_: failsafe_nav.sim.maps.FileMap
      path: bay
      sensor_range: ${env.sensor_range}
      landmark_radius: ${env.landmark_radius}
recorder:
  backend: rerun
  episodes: 2
  particles: true
  rays: true
checkpoint: null
resume: null
