# Defaults of every node of the graph (ros2 params format). `deep-learch-graph` and
# launch/deep_learch.launch.py pass this file to each node. The keys are wildcards, so a
# graph pushed into a namespace (/robot1/learner, ...) reads them all the same; each
# value equals the node's code default (test_parameters checks) except the expert's.
/**:
  ros__parameters:
    cost_max: 10.0                 # cost of grid value 99 (the cost mapping every node shares)
    autostart: true                # the lifecycle nodes (planners, learner) configure and
                                   # activate themselves; false under a lifecycle_manager

/**/world_publisher:
  ros__parameters:
    dataset: fully_observable      # fully_observable | lidar | moving_object
    data_file: ""                  # read scenes from a data set .npz instead of drawing them
    size: 32                       # cells per side
    seed: 0
    resolution: 0.1                # metres per cell
    origin_x: 0.0
    origin_y: 0.0
    frame_id: map
    rate: 2.0                      # scenes per second; 0: only on ~/next

# The expert: the planner executable as node `expert` on the true cost, its service
# remapped to expert/get_plan (the launch file and deep-learch-graph do so).
/**/expert:
  ros__parameters:
    cost_topic: true_cost
    cache_size: 64                 # one scene's 20 demonstrations hit one cached search

# The users' planner, on the learned cost map (service get_plan).
/**/planner:
  ros__parameters:
    cost_topic: learned_costmap
    unknown_cost: 5.0
    cache_size: 16
    executor: events               # rclpy's EventsExecutor; single: the SingleThreadedExecutor

/**/demonstrator:
  ros__parameters:
    demos_per_scene: 20
    min_distance: 0.25             # fraction of the grid side
    max_redraws: 20
    max_queued: 2000               # requests waiting, at most (the oldest dropped, counted)
    min_subscribers: 1             # hold requests until the learner listens (volatile topic)
    planner_service: expert/get_plan
    request_timeout: 10.0
    seed: 0

/**/learner:
  ros__parameters:
    # Deep-LEARCH settings (TrainConfig; `deep-learch train --help` says what each does).
    # The package's defaults: the measurements behind them are in the README.
    model: conv_only               # conv_only | conv_deconv | conv_deconv_linear
    width: 16
    upsample: resize               # encoder-decoders: resize | deconv (the paper's)
    padding: auto                  # auto (free for conv_only, replicate for the others) | free | replicate | zeros
    dilated: false                 # conv_only: six dilated convolutions (field 37; layers 6)
    layers: 4                      # conv_only: 3x3 convolutions (receptive field 2 layers + 1;
                                   # the launch file gives 6 with dataset:=lidar)
    heading_reach: 0               # conv_only: a gated branch raising the cost this many cells ahead
                                   # of a moving object (the launch file gives 32 with
                                   # dataset:=moving_object)
    heading_sparsity: 0.01         # the L1 pull of that branch towards 0
    heading_lr_scale: 0.01         # that branch's Adam step size over learning_rate
    inner_steps: 100               # K per LEARCH iteration (offline default 500: online,
                                   # the data grow between iterations)
    batch_scenes: 32
    learning_rate: 0.001
    precision: float32             # the projection's passes: float32 | bfloat16 (AMX, GPU)
    proximal: 0.001                # lambda1
    weight_decay: 0.00001          # lambda2
    eta: 0.1
    eta_schedule: constant         # constant | inverse (eta * m / (t + m))
    eta_m: 10.0
    exponentiated: true            # learn log-costs (exponentiated functional gradient)
    margin_scale: 0.1              # a of the margin loss (the paper's 1 biases the shape)
    margin_sigma: 2.0
    cost_floor: 0.05
    augmented_floor: 0.05
    validation_fraction: 0.2
    split_seed: 0
    seed: 0
    reset_each_iteration: false
    augment: true                  # the grid's 8 symmetries
    lethal_occupied: true          # occupied cells lethal (100 in learned_costmap)
    occupied_above: 2.0            # occupied cells learned at least 2x the costliest free one
    average: 0.0                   # moving average of the weights over iterations (0: off)
    min_scenes: 8
    max_scenes: 2000               # memory cap: the oldest scenes go first (counted)
    max_demos_per_scene: 200
    max_demos: 50000               # in all; beyond, the oldest scenes go (counted)
    max_pending: 5000              # demonstrations waiting for their scene
    pending_timeout: 10.0
    checkpoint: ""                 # e.g. learner.pt: written every iteration, resumed from on
                                   # start; learner.journal beside it keeps all input
    device: cpu                    # of the training process
    train_threads: 0               # training process threads (0: all cores but one, >= 1)
    compile_projection: false      # torch.compile the projection (1.5x a step on CPU)
    ray_address: ""                # plan on a Ray cluster: auto, local or HOST:PORT
