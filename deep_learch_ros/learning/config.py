"""
The settings of a Deep-LEARCH run (:class:`TrainConfig`) and the networks' choices.

Free of torch, so that a command line or a node that only reads or checks the settings
(``deep-learch plan --help`` builds every subcommand's flags from them) does not pay
for torch's import.
"""

from dataclasses import dataclass, field, fields

from .kind_defaults import kind_settings

NETWORKS = ('conv_only', 'conv_deconv', 'conv_deconv_linear')
UPSAMPLING = ('resize', 'deconv')
PADDINGS = ('auto', 'replicate', 'zeros', 'free')
#: The dilations of ``conv_only``'s six convolutions when ``dilated``.
DILATIONS = (1, 2, 4, 8, 2, 1)


def conv_only_problems(layers: int, dilated: bool) -> list:
    """Return what is wrong with a ``conv_only`` of ``layers`` layers (empty: nothing)."""
    problems = []
    if layers < 2:
        problems.append('layers must be at least 2')
    if dilated and layers != len(DILATIONS):
        problems.append(f'dilated conv_only has {len(DILATIONS)} layers, not {layers}: '
                        f'set layers to {len(DILATIONS)} with it')
    return problems


def _setting(default, help_text: str):
    """Return a TrainConfig field carrying its description (the CLI and node help)."""
    return field(default=default, metadata={'help': help_text})


#: The settings that make the network: a run cannot change them (the others it can,
#: from one iteration to the next: see :meth:`LearchTrainer.set_config`).
NETWORK_SETTINGS = ('model', 'width', 'upsample', 'padding', 'dilated', 'layers',
                    'heading_reach', 'exponentiated', 'cost_floor', 'seed')

#: Settings added after checkpoints were first written, each with the value that
#: reproduces the runs made before it: a checkpoint without one was trained so.
LATER_SETTINGS = {'occupied_above': 0.0, 'layers': 6, 'precision': 'float32',
                  'padding': 'zeros', 'upsample': 'deconv', 'heading_reach': 0,
                  'heading_sparsity': 0.0, 'heading_lr_scale': 1.0}

#: The projection's arithmetic: float32, or bfloat16 autocast of its forward and backward
#: passes (weights, Adam, the loss's sum and every prediction stay float32).
PRECISIONS = ('float32', 'bfloat16')


@dataclass(frozen=True)
class TrainConfig:
    """Every setting of a Deep-LEARCH run, with the defaults the README lists."""

    model: str = _setting('conv_only', 'network: ' + ', '.join(NETWORKS))
    width: int = _setting(16, 'channels per layer')
    upsample: str = _setting('resize', "the encoder-decoders' 2x upsampling: resize (bilinear, "
                             "then a 3x3 convolution) or the paper's deconv (transposed "
                             'convolution)')
    padding: str = _setting('auto', "the map's outside: free (conv_only alone: free space, "
                            'as the true cost has it), replicate (each convolution extends the '
                            "edge), zeros (PyTorch's default, which frames the map's edge), or "
                            'auto: free for conv_only, replicate for the encoder-decoders')
    dilated: bool = _setting(False, 'conv_only of six dilated convolutions (receptive field 37 '
                             'cells; with layers 6)')
    layers: int = _setting(4, "conv_only's 3x3 convolutions (receptive field 2 layers + 1 "
                           'cells; 6 on lidar data, see for_kind; the paper: 6)')
    heading_reach: int = _setting(0, 'conv_only: a branch that raises the cost up to this '
                                  "many cells ahead of a moving object's heading pixels, "
                                  'exactly 0 elsewhere (0: none; 32 on moving_object data, '
                                  'see for_kind)')
    heading_sparsity: float = _setting(1e-2, 'with heading_reach: the weight of the heading '
                                       "branch's mean in the projection's loss (an L1 pull "
                                       'to 0 where no path holds it up)')
    heading_lr_scale: float = _setting(0.01, "with heading_reach: the heading branch's Adam "
                                       'step size, times learning_rate (at 0.1 and 1 its '
                                       'training runs away on some seeds)')
    inner_steps: int = _setting(500, 'K, CNN training steps per LEARCH iteration')
    batch_scenes: int = _setting(32, 'scenes per projection batch')
    learning_rate: float = _setting(1e-3, "Adam's step size")
    precision: str = _setting('float32', "the projection's forward and backward passes: "
                              'float32, or bfloat16 (autocast; fast where the CPU has AMX '
                              'or on a GPU, slower elsewhere; predictions stay float32)')
    proximal: float = _setting(1e-3, 'lambda1, the proximal term |w - w_t|^2')
    weight_decay: float = _setting(1e-5, 'lambda2, the weight decay |w|^2')
    eta: float = _setting(0.1, 'functional-gradient step size')
    eta_schedule: str = _setting('constant', 'constant, or inverse: eta_t = eta m / (t + m)')
    eta_m: float = _setting(10.0, 'm of the inverse schedule')
    exponentiated: bool = _setting(True, 'learn log-costs (exponentiated functional '
                                   'gradient, c = exp(f)); else costs, clamped at the floor')
    margin_scale: float = _setting(0.1, 'a of the margin loss (the paper: 1)')
    margin_sigma: float = _setting(2.0, 's of the margin loss, cells')
    cost_floor: float = _setting(0.05, 'least cost (and least regression target)')
    augmented_floor: float = _setting(0.05, 'least loss-augmented cost')
    validation_fraction: float = _setting(0.2, 'share of the scenes held out')
    split_seed: int = _setting(0, 'seed of the train/validation split')
    seed: int = _setting(0, "seed of the network's initialisation and the batches")
    reset_each_iteration: bool = _setting(False, 're-initialise the CNN every iteration (an '
                                          'ablation; the paper warm-starts)')
    augment: bool = _setting(True, "train each projection batch under one of the grid's 8 "
                             'symmetries, drawn at random (the paper does not augment)')
    lethal_occupied: bool = _setting(True, 'plan with the occupied cells lethal, in training '
                                     "and evaluation alike (off: the paper's all-learned "
                                     'setting)')
    occupied_above: float = _setting(2.0, 'with lethal_occupied: each occupied cell learned '
                                     'below this many times the costliest free cell of its '
                                     'scene is regressed up to that, so the network prices the '
                                     'obstacles that lethal planning never teaches it (plans on '
                                     'the cost as learned then go round them); 0: off')
    average: float = _setting(0.0, 'decay of a moving average of the weights over iterations, '
                              'the network evaluated, published and checkpointed as the '
                              "result (training goes on from the last iteration's); 0: the "
                              "last iteration's weights")

    def __post_init__(self):
        problems = []
        if self.model not in NETWORKS:
            problems.append(f'model must be one of {", ".join(NETWORKS)}')
        for name in ('width', 'inner_steps'):
            if getattr(self, name) < 1:
                problems.append(f'{name} must be at least 1')
        if self.batch_scenes < 2:
            problems.append('batch_scenes must be at least 2 (BatchNorm needs a batch)')
        for name in ('learning_rate', 'eta', 'eta_m', 'margin_sigma', 'cost_floor',
                     'augmented_floor', 'heading_lr_scale'):
            if not getattr(self, name) > 0:
                problems.append(f'{name} must be positive')
        for name in ('proximal', 'weight_decay', 'margin_scale', 'occupied_above',
                     'heading_sparsity'):
            if not getattr(self, name) >= 0:
                problems.append(f'{name} must be non-negative')
        if not 0 <= self.average < 1:
            problems.append('average must lie in [0, 1)')
        problems += conv_only_problems(self.layers, self.dilated)
        if self.heading_reach < 0:
            problems.append('heading_reach must be non-negative')
        if self.padding not in PADDINGS:
            problems.append(f'padding must be one of {", ".join(PADDINGS)}')
        elif self.padding == 'free' and self.model != 'conv_only':
            problems.append(f"padding free is conv_only's alone: set padding auto, replicate "
                            f'or zeros for {self.model}')
        if self.upsample not in UPSAMPLING:
            problems.append(f'upsample must be one of {", ".join(UPSAMPLING)}')
        if self.precision not in PRECISIONS:
            problems.append(f'precision must be one of {", ".join(PRECISIONS)}')
        if self.eta_schedule not in ('constant', 'inverse'):
            problems.append("eta_schedule must be 'constant' or 'inverse'")
        if not 0 < self.validation_fraction < 1:
            problems.append('validation_fraction must lie in (0, 1)')
        if problems:
            raise ValueError('invalid training configuration: ' + '; '.join(problems))

    @classmethod
    def paper(cls, **overrides) -> 'TrainConfig':
        """
        Return the paper's settings (with ``overrides``): what this package changed, undone.

        Conv-Deconv-Linear (the Figure 1 network) of width 32 with transposed
        convolutions and zero padding, K = 100, margin a = 1, no augmentation,
        and the all-learned cost: nothing lethal; ``conv_only``, if chosen, of
        the paper's six layers.
        """
        paper = {'model': 'conv_deconv_linear', 'width': 32, 'upsample': 'deconv',
                 'padding': 'zeros', 'inner_steps': 100, 'margin_scale': 1.0,
                 'augment': False, 'lethal_occupied': False, 'layers': 6}
        return cls(**{**paper, **overrides})

    @classmethod
    def for_kind(cls, kind: str, **overrides) -> 'TrainConfig':
        """
        Return the package's defaults for data sets of ``kind`` (with ``overrides``).

        :data:`.kind_defaults.KIND_SETTINGS`: six layers for lidar, the heading
        branch for the moving object; every other kind (and a stream of received
        scenes) gets the defaults.
        """
        return cls(**{**kind_settings(kind), **overrides})

    @classmethod
    def from_dict(cls, values: dict) -> 'TrainConfig':
        """Build a config from a dict, refusing unknown keys; a missing later one as before it."""
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(values) - known)
        if unknown:
            raise ValueError(f'unknown training settings: {", ".join(unknown)}')
        return cls(**{**LATER_SETTINGS, **values})

    def network_settings(self) -> dict:
        """Return the settings that make the network (:data:`NETWORK_SETTINGS`)."""
        return {name: getattr(self, name) for name in NETWORK_SETTINGS}

    def eta_at(self, t: int) -> float:
        """Return the functional-gradient step size of iteration t (0-based)."""
        if self.eta_schedule == 'inverse':
            return self.eta * self.eta_m / (t + self.eta_m)
        return self.eta
