"""
The Deep-LEARCH trainer (appendix of the paper, eqs. 2 to 5) and the single-step baseline.

One LEARCH iteration t:

1. the network's cost ``c`` for every training scene (one batched forward pass);
2. for every training demonstration d, the loss-augmented Field D* plan on
   ``max(c - l_d, augmented_floor)`` from its start to its goal (one batch, all cores);
3. functional-gradient targets ``c + eta_t (len_plan - len_demo)`` on the cells
   some path touched (:mod:`.functional_gradient`); with lethal occupied cells,
   also each occupied cell learned below ``occupied_above`` times its scene's
   costliest free cell gets that as its target;
4. the projection: ``inner_steps`` (K) Adam steps on batches of ``batch_scenes``
   scenes, minimising the masked squared error plus
   ``proximal/2 |w - w_t|^2 + weight_decay/2 |w|^2``, warm-started from ``w_t``.

The single-step Deep-IRL baseline is the same loop with K = 1: one backprop step
per planning round, whose gradient at ``w_t`` is the max-margin subgradient
``eta sum_x (len_demo(x) - len_plan(x)) dc(x)/dw``.

Everything random comes from ``seed``: the network's initialisation (torch) and
the projection's batches (a numpy generator whose state is checkpointed), so a
run resumed from its checkpoint continues exactly as an uninterrupted one.
"""

import copy
from dataclasses import asdict
import time

import numpy as np
import torch

from .augmentation import N_SYMMETRIES, symmetry_cells, turned_batch
from .checkpoint import CheckpointError, data_fingerprint
from .config import LATER_SETTINGS, NETWORK_SETTINGS, TrainConfig
from .costmaps import planning_costs
from .encoding import encode_occupancy
from .functional_gradient import (MarginLoss, occupied_targets, plan_loss_augmented,
                                  regression_targets)
from .inference import memory_format_for, network_for, predict_costs, resolve_device
from .metrics import demo_lengths, evaluate
from .networks import network_padding
from .projection import add_penalty_gradients, masked_regression_loss, projection_autocast
from ..planning import plan_many
from ..planning.geometry import path_costs
from ..worlds.dataset import split_scenes


class _Split:
    """
    One side of the split: its scenes, network inputs and margin maps.

    ``margin_cache`` (a dict) keeps each demonstration's margin map across
    calls, keyed by its scene id and points, for data that grow between
    iterations (the learner node).
    """

    def __init__(self, dataset, config, device, margin_cache=None):
        self.data = dataset
        # In the networks' layout: the projection gathers its batches from them in one copy.
        self.inputs = torch.from_numpy(encode_occupancy(dataset.occupancy)).to(
            device, memory_format=memory_format_for(device))
        # Keys into a stream's cache of margin maps (none without a cache).
        self.cache_keys = [] if margin_cache is None else [
            (int(dataset.scene_ids[dataset.demo_scene[d]]), dataset.demo(d).tobytes())
            for d in range(dataset.n_demos)]
        # The maps are made when first planned on here (never, planning on Ray).
        self.margins = MarginLoss.of(dataset, config.margin_scale, config.margin_sigma,
                                     self.cache_keys, margin_cache)
        self.lengths = demo_lengths(dataset.demo_points, dataset.demo_offsets)


class LearchTrainer:
    """Deep-LEARCH on one data set: :meth:`run` or :meth:`step`; checkpoints via :meth:`state`."""

    def __init__(self, dataset, config: TrainConfig, device: str = 'cpu', split=None,
                 compile_projection: bool = False, planner=plan_many):
        self.config = config
        self.device = resolve_device(device)
        # plan_many, or one of its signature (a RayPlanner): every plan of the run
        self.planner = planner
        # The projection's loss, forward and backward; compiled (lazily, on its first
        # call): faster a step on CPU (docs/speed.md), seconds to compile.
        self.regression_loss = (torch.compile(masked_regression_loss, dynamic=False)
                                if compile_projection else masked_regression_loss)
        self.memory_format = memory_format_for(self.device)
        self._margin_cache = {}
        size = dataset.occupancy.shape[1]
        if dataset.occupancy.shape[2] != size:
            raise ValueError('the networks take square grids, got '
                             f'{dataset.occupancy.shape[1:]}')
        self.set_data(dataset, split)
        torch.manual_seed(config.seed)
        self.net = self._new_network(size)
        self.averaged = None        # the moving average of the weights, when averaging
        self.rng = np.random.default_rng(config.seed)
        self.iteration = 0
        self.history = []

    def _new_network(self, size):
        return network_for(self.config, size).to(self.device, memory_format=self.memory_format)

    def set_data(self, dataset, split=None) -> None:
        """
        Train on ``dataset`` from now on (the network is kept).

        ``split`` is (train rows, validation rows); by default the seeded split
        of :func:`split_scenes`. A data set without ``true_cost`` (a stream of
        scenes and demonstrations) is fine: the true-cost metrics are then NaN.
        """
        if split is None:
            split = split_scenes(dataset.n_scenes, self.config.validation_fraction,
                                 self.config.split_seed)
        train, val = split
        self.fingerprint = data_fingerprint(dataset)
        self._make_splits(dataset.subset(train), dataset.subset(val))
        if self.train.data.n_demos == 0:
            raise ValueError('the training split has no demonstrations')

    def _make_splits(self, train, val) -> None:
        """Make both sides of the split (a stream's margin maps kept across calls)."""
        cache = self._margin_cache if train.is_stream else None
        self.train = _Split(train, self.config, self.device, cache)
        self.val = _Split(val, self.config, self.device, cache)
        if cache is not None:       # forget the demonstrations no longer in the data
            for key in set(cache) - set(self.train.cache_keys + self.val.cache_keys):
                del cache[key]

    def set_config(self, config: 'TrainConfig') -> None:
        """
        Train with ``config`` from the next iteration on; the network and data stay.

        Raises ValueError if ``config`` changes a setting that makes the network
        (:data:`NETWORK_SETTINGS`). A new margin remakes the margin maps.
        """
        changed = sorted(k for k, v in config.network_settings().items()
                         if v != getattr(self.config, k))
        if changed:
            raise ValueError(f'{", ".join(changed)} make the network and cannot change '
                             'during a run')
        margin = (config.margin_scale, config.margin_sigma)
        old_margin = (self.config.margin_scale, self.config.margin_sigma)
        self.config = config
        if margin != old_margin:
            self._margin_cache = {}
            self._make_splits(self.train.data, self.val.data)

    # ------------------------------------------------------------------ costs
    def result_network(self):
        """Return the network that is the run's result: the average when averaging."""
        return self.net if self.averaged is None else self.averaged

    def costs(self, inputs: torch.Tensor) -> np.ndarray:
        """Return the result's costs [N, H, W] (float64) for inputs [N, C, H, W], eval mode."""
        return predict_costs(self.result_network(), inputs)

    def _average(self) -> None:
        """Fold the new weights into the moving average (its first value: them)."""
        decay = self.config.average
        if not decay:
            self.averaged = None
            return
        if self.averaged is None:
            self.averaged = copy.deepcopy(self.net)
            return
        new = self.net.state_dict()
        with torch.no_grad():
            for key, value in self.averaged.state_dict().items():
                if value.dtype.is_floating_point:
                    value.mul_(decay).add_(new[key], alpha=1.0 - decay)
                else:                   # BatchNorm's step counter
                    value.copy_(new[key])

    # ------------------------------------------------------------- iteration
    def _parameter_groups(self, params: list) -> list:
        """
        Return Adam's parameter groups: ``params``, the heading branch's apart if there is one.

        The branch steps at ``heading_lr_scale`` times the learning rate: at the full
        rate its training ran away on the moving-object set (docs/learning_quality.md).
        """
        if self.net.heading is None:
            return params
        branch = {id(p) for p in self.net.heading.parameters()}
        return [{'params': [p for p in params if id(p) not in branch]},
                {'params': [p for p in params if id(p) in branch],
                 'lr': self.config.learning_rate * self.config.heading_lr_scale}]

    def project(self, targets: np.ndarray, mask: np.ndarray) -> float:
        """Run the K Adam steps of eq. 5 on (targets, mask) [N, H, W]; return the last loss."""
        cfg = self.config
        params = list(self.net.parameters())
        anchor = [p.detach().clone() for p in params]
        optimiser = torch.optim.Adam(self._parameter_groups(params), lr=cfg.learning_rate)
        target = torch.from_numpy(targets).to(self.device)
        keep = torch.from_numpy(mask).to(self.device)
        n = len(target)
        batch = min(cfg.batch_scenes, n)
        autocast = projection_autocast(self.device, cfg.precision)
        cells = symmetry_cells(target.shape[-1]).to(self.device)     # square grids only
        self.net.train()
        loss_value = float('nan')
        for idx, k in self._draw_batches(n, batch, mask.reshape(n, -1).any(1)):
            # The inputs are in the networks' layout, so is the batch: one compiled graph.
            x, y, m = turned_batch((self.train.inputs, target, keep),
                                   torch.from_numpy(idx).to(self.device), k, cells)
            with autocast:
                loss = self.regression_loss(self.net, x, y, m,
                                            log_space=cfg.exponentiated,
                                            sparsity=cfg.heading_sparsity)
            optimiser.zero_grad(set_to_none=True)
            loss.backward()
            add_penalty_gradients(params, anchor, cfg.proximal, cfg.weight_decay)
            optimiser.step()
            loss_value = float(loss.detach())
        return loss_value

    def _draw_batches(self, n: int, batch: int, has_cells: np.ndarray) -> list:
        """
        Return the projection's K batches: [(scenes [batch] int64, symmetry k)].

        Each step draws ``batch`` of the ``n`` scenes without replacement, and a
        symmetry where the configuration augments; a draw with no cell of D
        (``has_cells`` [n] bool) is no step and draws no symmetry. All drawn
        before the steps, in the order the steps would draw them: the same
        batches, drawn outside the steps' passes, whose caches they would cool.
        """
        batches = []
        for _ in range(self.config.inner_steps):
            idx = self.rng.choice(n, size=batch, replace=False)
            if has_cells[idx].any():
                batches.append((idx, int(self.rng.integers(N_SYMMETRIES))
                                if self.config.augment else 0))
        return batches

    def masked_loss(self, targets: np.ndarray, mask: np.ndarray) -> float:
        """
        Return the masked regression loss ``1/2 mean (y - c)^2`` over D, eval mode.

        (``log c`` in place of ``c`` when learning in log space.)
        """
        pred = predict_costs(self.net, self.train.inputs)
        if self.config.exponentiated:
            pred = np.log(pred)
        return float(0.5 * ((pred - targets)[mask] ** 2).mean())

    def _record(self, extra: dict) -> dict:
        t0 = time.perf_counter()
        metrics = evaluate(self.costs(self.val.inputs), self.val.margins, self.val.data,
                           self.config.augmented_floor, self.config.lethal_occupied,
                           self.planner)
        previous = self.history[-1] if self.history else {}
        row = {'iteration': self.iteration,
               'planner_calls': previous.get('planner_calls', 0) + extra.pop('plans', 0),
               'wall_seconds': previous.get('wall_seconds', 0.0) + extra.pop('seconds', 0.0),
               **extra, **{k: v for k, v in metrics.items() if k != 'planner_calls'},
               'val_planner_calls': metrics['planner_calls'],
               'eval_seconds': time.perf_counter() - t0}
        self.history.append(row)
        return row

    def loss_augmented_plans(self, learned: np.ndarray = None):
        """
        Return (costs [N, H, W] as planned on, the loss-augmented plans) of eq. 2.

        One plan per training demonstration, from its start to its goal, on
        ``max(c - l_d, augmented_floor)``; occupied cells lethal when the
        configuration says so. ``learned`` [N, H, W]: the network's costs of the
        training scenes, if the caller has them already.
        """
        cfg = self.config
        data = self.train.data
        if learned is None:
            # The loss-augmented plans of the network being trained (not of an average).
            learned = predict_costs(self.net, self.train.inputs)
        costs = planning_costs(learned, data.occupancy, cfg.lethal_occupied)
        return costs, plan_loss_augmented(costs, self.train.margins, data.demo_scene,
                                          cfg.augmented_floor, self.planner)

    def step(self) -> dict:
        """Run one LEARCH iteration, then evaluate on the validation scenes; return the row."""
        if not self.history:
            self._record({'train_loss': float('nan'), 'plan_seconds': 0.0,
                          'target_seconds': 0.0, 'projection_seconds': 0.0,
                          'regression_loss': float('nan')})
        cfg = self.config
        data = self.train.data
        t0 = time.perf_counter()
        learned = predict_costs(self.net, self.train.inputs)
        costs, plans = self.loss_augmented_plans(learned)
        t1 = time.perf_counter()
        demo_costs = path_costs(costs, data.demo_points, data.demo_offsets, data.demo_scene)
        train_loss = float(np.mean((demo_costs - plans.costs) / self.train.lengths))
        targets, mask = regression_targets(costs, data.demo_points, data.demo_offsets,
                                           plans.points, plans.offsets, data.demo_scene,
                                           cfg.eta_at(self.iteration), cfg.cost_floor,
                                           cfg.exponentiated)
        if cfg.lethal_occupied and cfg.occupied_above > 0:
            # No path enters a lethal cell, so these never overlap the paths' cells.
            extra, raise_ = occupied_targets(learned, data.occupancy, cfg.occupied_above,
                                             cfg.exponentiated)
            targets = np.where(raise_, extra, targets)
            mask |= raise_
        t2 = time.perf_counter()
        if cfg.reset_each_iteration:
            torch.manual_seed(cfg.seed + 1 + self.iteration)
            self.net = self._new_network(costs.shape[1])
        regression_loss = self.project(targets, mask)
        self._average()
        t3 = time.perf_counter()
        self.iteration += 1
        return self._record({'plans': data.n_demos, 'seconds': t3 - t0,
                             'train_loss': train_loss, 'plan_seconds': t1 - t0,
                             'target_seconds': t2 - t1, 'projection_seconds': t3 - t2,
                             'regression_loss': regression_loss})

    def run(self, iterations: int, callback=None) -> list:
        """Step until ``iterations`` iterations are done; ``callback(row)`` after each."""
        while self.iteration < iterations:
            row = self.step()
            if callback is not None:
                callback(row)
        return self.history

    # ---------------------------------------------------------- checkpoints
    def state(self) -> dict:
        """
        Return the checkpoint dict of this run (see :mod:`.checkpoint`).

        ``model_state`` is the result (:meth:`result_network`), what a user of the
        checkpoint gets; when averaging, ``training_state`` holds the weights training
        goes on from.
        """
        state = {'config': asdict(self.config), 'model_state': self.result_network().state_dict(),
                 'iteration': self.iteration, 'rng_state': self.rng.bit_generator.state,
                 'history': [dict(row) for row in self.history], 'data': self.fingerprint}
        if self.averaged is not None:
            state['training_state'] = self.net.state_dict()
        return state

    def load_state(self, state: dict, same_run: bool = True) -> None:
        """
        Continue from a checkpoint dict; raises :class:`CheckpointError` if it does not fit.

        ``same_run``: every setting must be the checkpoint's (a resumed offline run
        continues exactly as it would have); else only those that make the network
        (:data:`NETWORK_SETTINGS`), and training goes on with this trainer's others
        (the learner node, whose settings may change while it runs).
        """
        theirs, ours = {**LATER_SETTINGS, **state['config']}, asdict(self.config)
        for settings in (theirs, ours):     # 'auto' is the padding it builds: free is auto's
            settings['padding'] = network_padding(settings.get('model'), settings['padding'])
        keys = set(theirs) | set(ours) if same_run else NETWORK_SETTINGS
        diff = sorted(k for k in keys if theirs.get(k) != ours.get(k))
        if diff:
            raise CheckpointError(f'the checkpoint was trained with other settings '
                                  f'({", ".join(diff)}), e.g. model {theirs.get("model")!r}')
        if state['data'] != self.fingerprint:
            raise CheckpointError('the checkpoint was trained on another data set')
        try:
            self.net.load_state_dict(state.get('training_state', state['model_state']))
            self.averaged = None
            if 'training_state' in state and self.config.average:
                self.averaged = copy.deepcopy(self.net)
                self.averaged.load_state_dict(state['model_state'])
        except (RuntimeError, KeyError, TypeError) as exc:
            raise CheckpointError(f'the checkpoint does not fit the {self.config.model} '
                                  f'network ({str(exc).splitlines()[0][:150]})')
        try:
            self.rng.bit_generator.state = state['rng_state']
        except (TypeError, ValueError, KeyError) as exc:
            raise CheckpointError(f'the checkpoint has a bad generator state ({exc})')
        self.iteration = int(state['iteration'])
        self.history = [dict(row) for row in state['history']]
